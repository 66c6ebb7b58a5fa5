"""Where a learned policy's cost goes, and when it leaves the plan: a probe (docs/imitation.md).

    python scripts/evidence/terminal_errors.py --model results/models/dagger/reach_speed/\
mbcs-n1000L-1000-s0.pt [--task reach_speed] [--out results/terminal_errors_reach_speed.md]

On each of the suite's instances of the task (suite v3, nominal track, the imitation runs'
settings) the model drives one episode and the instance's expert plan is re-solved
(``solve_expert``, as the suite's ``J*``). Per instance: ``J*``; the learner's ``J`` split
into its effort ``w2 sum |u|^2 dt``, its running cost (barrier, twist) and its terminal cost
``w_final q_final``; the final gripper's distance to the target and, for ``reach_speed``,
its velocity error ``|de/dt - v_final|`` [m/s] and the target speed; and the gripper's
distance from the plan's gripper at 25, 50, 75, 90 and 100 % of the horizon [m].
"""

from __future__ import annotations

import argparse

import numpy as np

FRACTIONS = (0.25, 0.5, 0.75, 0.9, 1.0)


def main() -> int:
    from arm_env.dynamics import gripper_position, gripper_velocity
    from arm_env.rollout import rollout_episode
    from arm_env.tasks import TASK_NAMES, Task
    from arm_env.train import dagger
    from arm_env.train.bc import BCPolicy
    from arm_env.train.common import make_env, write_text
    from arm_env.train.policies import NOMINAL_BOUND

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--task", default="reach_speed", choices=TASK_NAMES)
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()

    policy = BCPolicy.load(args.model)
    suite, episodes, _, params = dagger.task_suite(args.task)
    env_cfg = suite["env"]
    head = ["instance", "J*", "J", "effort", "running", "terminal", "final distance [m]",
            "final speed error [m/s]", "target speed [m/s]"] + [
            f"off plan at {int(100 * f)} % [m]" for f in FRACTIONS]
    lines = [f"# Where the cost goes: {args.model.split('/')[-1]} on {args.task} "
             f"({len(episodes)} suite instances, nominal)", "",
             f"Command: `python scripts/evidence/terminal_errors.py --model {args.model} "
             f"--task {args.task}`", "", "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    summary: list[tuple[float, ...]] = []
    for ep in episodes:
        task = Task.from_dict(ep["task"], params)
        env = make_env(task=task, observation="goal", dt=env_cfg["dt"],
                       horizon=env_cfg["horizon"], action_bound=NOMINAL_BOUND)
        try:
            run = rollout_episode(env, policy, seed=ep["seed"], record=True,
                                  transform=lambda a: np.clip(a, -NOMINAL_BOUND, NOMINAL_BOUND))
        finally:
            env.close()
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
        n = len(states) - 1
        off = []
        for f in FRACTIONS:
            k = min(round(f * (len(plan.states) - 1)), n)
            off.append(float(np.linalg.norm(gripper_position(params, states[k])
                                            - gripper_position(params, plan.states[k]))))
        cost = effort + running + terminal
        summary.append((cost / ep["optimal_cost"], effort / ep["optimal_cost"], dist, dv, *off))
        cells = [ep["id"], f"{ep['optimal_cost']:.3g}", f"{cost:.3g}", f"{effort:.3g}",
                 f"{running:.3g}", f"{terminal:.3g}", f"{dist:.3f}", f"{dv:.3f}",
                 f"{speed:.2f}"] + [f"{o:.3f}" for o in off]
        lines.append("| " + " | ".join(cells) + " |")
        print(" ".join(cells), flush=True)
    med = np.nanmedian(np.array(summary), axis=0)
    lines += ["", f"Medians over the instances: J/J* {med[0]:.3g}, effort/J* {med[1]:.3g}, "
              f"final distance {med[2]:.3f} m, final speed error {med[3]:.3f} m/s; off the "
              "plan's gripper " + ", ".join(f"{o:.3f} m at {int(100 * f)} %"
                                            for f, o in zip(FRACTIONS, med[4:])) + "."]
    text = "\n".join(lines) + "\n"
    print(lines[-1])
    if args.out:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
