"""How precise must a policy be? The expert's plans and its own feedback law under action noise.

    python scripts/evidence/plan_sensitivity.py [--tasks reach_speed ...] [--rollouts 8]
        [--model TASK=results/models/dagger/<task>/<model>.pt ...]
        [--out results/plan_sensitivity.md]

On each suite instance (suite v3, the imitation runs' settings ``dt = 1e-2``, ``N = 100``) the
expert's plan is re-solved (``solve_expert``, as the suite's ``J*``) and measured:

* its joint rates: the largest ``|dtheta_i|`` along the plan and at its last state [rad/s],
  and the largest travel of a joint angle (``theta_1``, ``theta_2 - theta_1``,
  ``theta_3 - theta_2``) from start to end, in turns;
* the expert's own closed-loop law ``u = ubar^k + K^k (x - xbar^k)`` (4.8) with a relative
  action error added at every step: white noise ``s * RMS(ubar) * N(0, 1)`` (per joint,
  drawn anew each step) or a bias ``s * RMS(ubar) * b`` (``b ~ N(0, I)`` drawn once per
  episode), ``s`` in :data:`LEVELS`, ``--rollouts`` episodes each; median ``J / J*`` and success
  (final gripper within the task's ``success_radius``) over instances and episodes;
* with ``--model TASK=PATH``: that learner's actions at the plan's own states (the learner's
  mode picked at the plan's first state, as in an episode), their error against the plan's
  controls relative to the plan's RMS control, ``|pi(xbar^k) - ubar^k| / |RMS(ubar)|``,
  median over the steps and instances, at the start, middle and end of the horizon.

Seeded (``default_rng(0)`` per instance): the output is reproducible.
"""

from __future__ import annotations

import argparse

import numpy as np

LEVELS = (0.01, 0.03, 0.1, 0.3)
KINDS = ("white", "bias")


def closed_loop_costs(task, params, plan, level: float, kind: str, rollouts: int,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``J`` (``inf`` where the arm diverged) and final gripper distance of ``rollouts``
    episodes of the plan's feedback law with a relative action error (``kind`` ``"white"``
    or ``"bias"``, size ``level``). The error is additive, so each episode is the solver's
    closed-loop forward pass (``arm_env.baselines.forward.forward_pass``) with the error in
    its feedforward controls."""
    from arm_env.baselines.forward import forward_pass
    from arm_env.dynamics import gripper_position

    Xb, Ub, K = (np.asarray(a, dtype=np.float64) for a in (plan.states, plan.controls,
                                                          plan.gains))
    scale = np.sqrt((Ub ** 2).mean(axis=0))
    n = params.n_steps
    bias = rng.standard_normal((rollouts, 3))
    noise = rng.standard_normal((n, rollouts, 3)).swapaxes(0, 1) if kind == "white" else \
        np.broadcast_to(bias[:, None], (rollouts, n, 3))
    X, U, ok = forward_pass(np.broadcast_to(np.asarray(task.x_start, dtype=np.float64),
                                            (rollouts, 9)),
                            np.broadcast_to(Xb, (rollouts, *Xb.shape)), Ub + level * scale * noise,
                            np.broadcast_to(K, (rollouts, *K.shape)), np.zeros((rollouts, n, 3)),
                            np.zeros(rollouts), params.constants, params.dt)
    J = np.full(rollouts, np.inf)
    dist = np.full(rollouts, np.inf)
    if ok.any():
        J[ok] = np.asarray(task.total_cost(params, X[ok], U[ok]), dtype=np.float64)
        dist[ok] = np.linalg.norm(gripper_position(params, X[ok, -1])
                                  - np.asarray(task.target_point), axis=-1)
    return np.where(np.isfinite(J), J, np.inf), dist


def learner_errors(policy, task, plan, params) -> np.ndarray:
    """``|pi(xbar^k) - ubar^k| / |RMS(ubar)|`` for ``k = 0..N-1`` (the learner's goal
    observation of each plan state, its mode held from the first, as in an episode)."""
    Ub = np.asarray(plan.controls, dtype=np.float64)
    scale = float(np.linalg.norm(np.sqrt((Ub ** 2).mean(axis=0))))
    goal = task.goal()
    state = None
    errs = []
    for k in range(params.n_steps):
        obs = np.concatenate([plan.states[k], [k / params.n_steps], goal]).astype(np.float32)
        act, state = policy.predict(obs, state=state, episode_start=np.array([k == 0]))
        errs.append(float(np.linalg.norm(np.asarray(act, dtype=np.float64) - Ub[k])) / scale)
    return np.asarray(errs)


def main() -> int:
    from arm_env.tasks import TASK_NAMES, Task
    from arm_env.train import dagger
    from arm_env.train.bc import BCPolicy
    from arm_env.train.common import write_text
    from arm_env.train.suite import load_suite, suite_params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=list(TASK_NAMES), choices=TASK_NAMES)
    ap.add_argument("--rollouts", type=int, default=8, help="noisy episodes per instance")
    ap.add_argument("--model", action="append", default=[], metavar="TASK=PATH",
                    help="also measure this learner's action error on the plans' states")
    ap.add_argument("--out", default=None, help="also write the tables here (markdown)")
    args = ap.parse_args()
    if not 1 <= args.rollouts <= 1000:
        ap.error(f"--rollouts must be in [1, 1000], got {args.rollouts}")
    models = {}
    for spec in args.model:
        task_name, sep, path = spec.partition("=")
        if not sep or task_name not in TASK_NAMES:
            ap.error(f"--model takes TASK=PATH with TASK one of {list(TASK_NAMES)}, got {spec!r}")
        try:
            models[task_name] = (path, BCPolicy.load(path))
        except (FileNotFoundError, ValueError) as exc:
            ap.error(str(exc))

    suite = load_suite()
    params = suite_params(suite)
    head = ["task", "instances", "max joint rate [rad/s]", "final joint rate [rad/s]",
            "joint travel [turns]"] + [f"{kind} {s:g}" for kind in KINDS for s in LEVELS]
    lines = ["# How precise must a policy be? The expert's plans under action errors", "",
             "Command: `python scripts/evidence/plan_sensitivity.py " + " ".join(
                 ["--tasks", *args.tasks, "--rollouts", str(args.rollouts)]
                 + [f"--model {s}" for s in args.model]) + "`", "",
             "Plans: median over the suite's instances of the largest joint rate along the "
             "plan, at its last state, and of the largest joint's travel. Noise columns: the "
             "expert's closed-loop law (4.8) with a relative action error (white: drawn each "
             "step; bias: drawn once per episode) of that size times the plan's RMS control; "
             "median `J / J*` and success % over instances x episodes.", "",
             "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    learner_lines: list[str] = []
    for name in args.tasks:
        eps = [ep for ep in suite["episodes"] if ep["task"]["name"] == name]
        rates, final, travel = [], [], []
        cells: dict[tuple[str, float], tuple[list, list]] = {
            (kd, s): ([], []) for kd in KINDS for s in LEVELS}
        errs = []
        for ep in eps:
            task = Task.from_dict(ep["task"], params)
            plan = dagger.solve_plan((task, params))
            X = np.asarray(plan.states)
            rates.append(float(np.abs(X[:, 3:6]).max()))
            final.append(float(np.abs(X[-1, 3:6]).max()))
            joints = np.diff(np.c_[np.zeros(len(X)), X[:, :3]], axis=1)
            travel.append(float(np.abs(joints[-1] - joints[0]).max() / (2 * np.pi)))
            rng = np.random.default_rng(0)
            for kd in KINDS:
                for s in LEVELS:
                    J, dist = closed_loop_costs(task, params, plan, s, kd, args.rollouts, rng)
                    cells[(kd, s)][0].extend(J / ep["optimal_cost"])
                    cells[(kd, s)][1].extend(dist < task.success_radius)
            if name in models:
                errs.append(learner_errors(models[name][1], task, plan, params))
        row = [name, str(len(eps)), f"{np.median(rates):.1f}", f"{np.median(final):.1f}",
               f"{np.median(travel):.2f}"] + [
            f"{np.median(cells[c][0]):.3g}, {100 * np.mean(cells[c][1]):.0f} %" for c in cells]
        lines.append("| " + " | ".join(row) + " |")
        print(" ".join(row), flush=True)
        if errs:
            E = np.stack(errs)
            n = E.shape[1]
            parts = {"first tenth": E[:, :n // 10], "middle": E[:, 2 * n // 5:3 * n // 5],
                     "last tenth": E[:, -(n // 10):], "all steps": E}
            learner_lines.append(f"| {name} | `{models[name][0]}` | " + " | ".join(
                f"{np.median(v):.3f}" for v in parts.values()) + " |")
    if learner_lines:
        lines += ["", "Learners' actions at the plans' states (unseen suite instances): median "
                  "`|pi(xbar^k) - ubar^k| / |RMS(ubar)|`", "",
                  "| task | model | first tenth | middle fifth | last tenth | all steps |",
                  "|---|---|---|---|---|---|", *learner_lines]
        print("\n".join(learner_lines))
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
