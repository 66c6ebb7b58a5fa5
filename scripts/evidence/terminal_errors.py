"""Where a learned policy's cost goes, and when it leaves the plan: a probe (docs/imitation.md).

    python scripts/evidence/terminal_errors.py --model results/models/dagger/reach_speed/\
mbcs-n1000L-1000-s0.pt [--task reach_speed] [--out results/terminal_errors_reach_speed.md]

On each of the suite's instances of the task (suite v3, nominal track, the imitation runs'
settings) the model drives one episode and the instance's expert plan is re-solved
(``solve_expert``, as the suite's ``J*``). Per instance: ``J*``; the learner's ``J`` split
into its effort ``w2 sum |u|^2 dt``, its running cost (barrier, twist) and its terminal cost
``w_final q_final``; the final gripper's distance to the target and, for ``reach_speed``,
its velocity error ``|de/dt - v_final|`` [m/s] and the target speed; for ``reach_state``
the terminal cost ``w_final |x - x_final|^2`` split into its angles', rates' and torques'
parts; and the gripper's
distance from the plan's gripper at 25, 50, 75, 90 and 100 % of the horizon [m].
"""

from __future__ import annotations

import argparse

import numpy as np

FRACTIONS = (0.25, 0.5, 0.75, 0.9, 1.0)


class ExactLastStep:
    """``model`` with its action at the last step ``k = N - 1`` replaced by the one-step
    optimum of the task's cost: the last action enters ``J`` only through its effort and the
    terminal cost of the next state, ``min_u w2 |u|^2 dt + w_final q_final(f(x^N, u))``,
    solved by one Newton step from the model's action with the project's own step Jacobian
    (3.4) and cost derivatives (exact where ``q_final`` is quadratic in the state and the step
    linear in ``u``, as for ``reach_state``: the action moves only the next torques)."""

    def __init__(self, model, task, params) -> None:
        self.model, self.task, self.params = model, task, params

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        from arm_env.dynamics import step, step_jacobians

        action, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                           deterministic=deterministic)
        p = self.params
        if round(float(obs[9]) * p.n_steps) != p.n_steps - 1:
            return action, state
        x, u = np.asarray(obs[:9], dtype=np.float64), np.asarray(action, dtype=np.float64)
        _, g_x, h_xx = self.task.terminal_derivatives(p, step(p, x, u))
        _, g_u, h_uu = self.task.effort_derivatives(u, scale=p.dt)
        f_u = step_jacobians(p, x)[1]
        return u - np.linalg.solve(h_uu + f_u.T @ h_xx @ f_u, g_u + f_u.T @ g_x), state


def main() -> int:
    from arm_env.dynamics import gripper_position, gripper_velocity
    from arm_env.tasks import TASK_NAMES, Task
    from arm_env.train import dagger
    from arm_env.train.common import write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--task", default=None, choices=TASK_NAMES,
                    help="default: the task the model was trained on (its file's meta)")
    ap.add_argument("--exact-last-step", action="store_true",
                    help="replace the model's last action by the one-step optimum (a "
                         "probe of how much of J the last action costs; reach_state's "
                         "terminal cost weighs the torques it sets)")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()

    try:
        policy, args.task, suite, episodes, params = dagger.probe_setup(args.model, args.task)
    except ValueError as exc:
        ap.error(str(exc))
    model = policy
    env_cfg = suite["env"]
    head = ["instance", "J*", "J", "effort", "running", "terminal", "final distance [m]",
            "final speed error [m/s]", "target speed [m/s]",
            "terminal: angles / rates / torques"] + [
            f"off plan at {int(100 * f)} % [m]" for f in FRACTIONS]
    probe = " --exact-last-step" if args.exact_last_step else ""
    lines = [f"# Where the cost goes: {args.model.split('/')[-1]} on {args.task} "
             f"({len(episodes)} suite instances, nominal{', the last action exact' * bool(probe)})",
             "", f"Command: `python scripts/evidence/terminal_errors.py --model {args.model} "
             f"--task {args.task}{probe}`", "", "| " + " | ".join(head) + " |",
             "|---" * len(head) + "|"]
    summary: list[tuple[float, ...]] = []
    for ep in episodes:
        task = Task.from_dict(ep["task"], params)
        if args.exact_last_step:
            policy = ExactLastStep(model, task, params)
        run = dagger.learner_episode(policy, task, env_cfg, ep["seed"])
        plan = dagger.solve_plan((task, params))
        states = np.asarray(run.observations)[:, :9]
        effort = sum(i["cost_effort"] for i in run.infos[1:])
        running = sum(i["cost_running"] for i in run.infos[1:])
        terminal = run.final_info["cost_terminal"]
        dist = run.final_info["distance"]
        if task.target_velocity is not None:
            dv = float(np.linalg.norm(gripper_velocity(params, states[-1])
                                      - np.asarray(task.target_velocity)))
            speed = float(np.linalg.norm(task.target_velocity))
        else:
            dv = speed = float("nan")
        if task.target_state is not None:  # reach_state: w_final |x - x_final|^2 by group
            err = states[-1] - np.asarray(task.target_state)
            parts = [task.w_final * float(err[g] @ err[g])
                     for g in (slice(0, 3), slice(3, 6), slice(6, 9))]
            split = " / ".join(f"{v:.3g}" for v in parts)
        else:
            parts, split = [float("nan")] * 3, "-"
        n = len(states) - 1
        off = []
        for f in FRACTIONS:
            k = min(round(f * (len(plan.states) - 1)), n)
            off.append(float(np.linalg.norm(gripper_position(params, states[k])
                                            - gripper_position(params, plan.states[k]))))
        cost = effort + running + terminal
        summary.append((cost / ep["optimal_cost"], effort / ep["optimal_cost"], dist, dv, *off,
                        *parts))
        cells = [ep["id"], f"{ep['optimal_cost']:.3g}", f"{cost:.3g}", f"{effort:.3g}",
                 f"{running:.3g}", f"{terminal:.3g}", f"{dist:.3f}", f"{dv:.3f}",
                 f"{speed:.2f}", split] + [f"{o:.3f}" for o in off]
        lines.append("| " + " | ".join(cells) + " |")
        print(" ".join(cells), flush=True)
    table = np.array(summary)
    med = [float(np.median(c)) if np.isfinite(c).any() else float("nan") for c in table.T]
    speed_error = f"{med[3]:.3f} m/s" if np.isfinite(med[3]) else "- (no target velocity)"
    lines += ["", f"Medians over the instances: J/J* {med[0]:.3g}, effort/J* {med[1]:.3g}, "
              f"final distance {med[2]:.3f} m, final speed error {speed_error}; off the "
              "plan's gripper " + ", ".join(
                  f"{o:.3f} m at {int(100 * f)} %"
                  for f, o in zip(FRACTIONS, med[4:4 + len(FRACTIONS)])) + "."]
    if args.task == "reach_state":
        a, r, q = med[4 + len(FRACTIONS):]
        lines[-1] += (f" Terminal cost by part of the state: angles {a:.3g}, rates {r:.3g}, "
                      f"torques {q:.3g}.")
    text = "\n".join(lines) + "\n"
    print(lines[-1])
    if args.out:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
