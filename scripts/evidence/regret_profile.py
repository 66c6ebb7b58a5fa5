"""Where along its episode a learned policy loses the optimum: a probe (docs/imitation.md).

    python scripts/evidence/regret_profile.py --model results/models/dagger/reach_speed/\
mbcs-n4000LR-4000-s0.pt [--task reach_speed] [--out results/regret_profile_reach_speed.md]

On each suite instance of the task (suite v3, nominal track, the imitation runs' settings)
the model drives one episode. At every fifth step ``k`` (and each of the last five) the expert
re-solves the remaining horizon from the learner's state ``x_k``, which gives

    A(k) = (the learner's cost of steps 0 .. k-1) + V*(x_k, k),

the cost the episode could still reach if the expert took over at step ``k`` (the
principle of optimality; ``V*`` as the best continuation found within the action bound, and
without it, :func:`achievable`):
``A(0) = J*``, ``A(N) = J``. Where ``A`` jumps is where the learner's actions lose the
optimum; a flat start and a late jump mean a terminal-precision gap (as ``reach_state``'s
last action, docs/imitation.md#the-last-action-2026-12-21), an early rise a policy that
leaves the plan. ``A(k) < J*`` means the learner's state leads to a lower minimum than the
expert's plan. Per instance: ``A(k) / J*`` at a few steps and the share of the
regret ``J - J*`` lost in each part of the horizon; then the medians.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

STEPS = (0.25, 0.5, 0.75, 0.9, 0.95, 0.98, 0.99)
SPANS = ((0.0, 0.5), (0.5, 0.9), (0.9, 1.0))


def clipped_continuation(task, params, k: int, x: np.ndarray, sol, bound: float) -> float:
    """``J`` of steps ``k .. N-1`` from ``x`` when the re-solved plan ``sol`` of that
    remaining horizon is followed with its feedback law (4.8), each action clipped to
    ``+-bound``: a continuation the bounded environment can execute, run as an episode of
    that remaining horizon (the environment's cost, its divergence penalty included)."""
    from arm_env.train.dagger import learner_episode

    rem = params.n_steps - k

    def act(obs: np.ndarray) -> np.ndarray:
        j = min(round(float(obs[9]) * rem), rem - 1)
        return np.clip(sol.controls[j] + sol.gains[j] @ (obs[:9] - sol.states[j]), -bound,
                       bound)

    sub = task.replace(x_start=tuple(float(v) for v in x))
    run = learner_episode(act, sub, {"dt": params.dt, "horizon": rem * params.dt})
    return -float(run.total_return)


def achievable(task, params, plan, states: np.ndarray, actions: np.ndarray,
               stage_costs: np.ndarray, bound: float, every: int = 5) -> dict[str, np.ndarray]:
    """``A(k)`` along the learner's ``states (N+1, 9)``, ``actions (N, 3)`` with its
    per-step costs ``stage_costs (N,)`` (the terminal cost inside the last), at every
    ``every``-th step and at each of the last ``every`` steps (``nan`` elsewhere); see the
    module docstring.

    ``V*(x_k, k)`` is the lower of two iLQR solves of the remaining horizon from ``x_k``: one
    from the learner's own remaining actions, one from the previous such step's best plan,
    shifted (so that the chain stays in the expert plan's minimum, from which it starts at
    ``k = 0``). iLQR knows no action bound, so this ``"free"`` ``A`` may ask for actions the
    environment clips; ``"bounded"`` is what a continuation within ``+-bound`` reaches: the
    lower of the learner's own rest (so it is at most ``J``) and that plan followed with its
    feedback law, clipped (:func:`clipped_continuation`). ``"peak"``: the largest ``|u|`` of
    the re-solved plan; ``"controls"``: the learner's controls to the step of the lowest free
    ``A``, that re-solve's after (``J`` of them is that ``A``).
    """
    from arm_env.train.labeller import best_rest_plan

    n = params.n_steps
    free, bounded, peak = (np.full(n + 1, np.nan) for _ in range(3))
    so_far = np.concatenate(([0.0], np.cumsum(stage_costs)))
    steps = sorted({*range(0, n, every), *range(max(n - every, 0), n)})
    prev, prev_k = plan.controls, 0
    best_controls, lowest = np.asarray(plan.controls, np.float64), float(plan.cost)
    complete = len(stage_costs) == n
    for k in steps:
        if k >= len(actions):
            break
        best = best_rest_plan(task, params, states[k], k,
                              [np.asarray(actions[k:], np.float64), prev[k - prev_k:]])
        if best is None:
            continue
        free[k] = so_far[k] + best.cost
        peak[k] = float(np.abs(best.controls).max())
        own = so_far[n] - so_far[k] if complete else float("inf")
        bounded[k] = so_far[k] + min(own, clipped_continuation(task, params, k, states[k],
                                                               best, bound))
        prev, prev_k = best.controls, k
        if free[k] < lowest:
            lowest = free[k]
            best_controls = np.concatenate((actions[:k], best.controls))
    if complete:
        free[n] = bounded[n] = so_far[n]
    return {"free": free, "bounded": bounded, "peak": peak, "controls": best_controls}


def main() -> int:
    from arm_env.baselines.verify import polish
    from arm_env.registration import RL_ACTION_BOUNDS
    from arm_env.tasks import TASK_NAMES, Task
    from arm_env.train import dagger
    from arm_env.train.common import write_json, write_text
    from arm_env.train.suite import LOWER_TOL, store_lower_optimum

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--task", default=None, choices=TASK_NAMES,
                    help="default: the task the model was trained on (its file's meta)")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    ap.add_argument("--store", action="append", default=[], metavar="SUITE",
                    help="where some A(k) < J*: polish those controls (L-BFGS, IPOPT) and store "
                         "a lower J* in this suite file (its same instances; repeatable)")
    args = ap.parse_args()

    try:
        policy, args.task, suite, episodes, params = dagger.probe_setup(args.model, args.task)
    except ValueError as exc:
        ap.error(str(exc))
    env_cfg = suite["env"]
    n = params.n_steps
    bound = float(RL_ACTION_BOUNDS[args.task])
    head = (["instance", "J*", "J / J*"] + [f"A at {int(100 * f)} %" for f in STEPS]
            + [f"regret in {int(100 * a)}-{int(100 * b)} %" for a, b in SPANS]
            + ["free A at 90 %", "re-solve's peak at 90 % [N·m/s]"])
    lines = [f"# Where the optimum is lost: {args.model.split('/')[-1]} on {args.task} "
             f"({len(episodes)} suite instances, nominal)", "",
             f"Command: `python scripts/evidence/regret_profile.py --model {args.model} "
             f"--task {args.task}`", "",
             "`A(k) / J*`: the learner's cost of steps `0 .. k-1` plus the best continuation "
             f"within the RL-ready id's action bound ({bound:g} N·m/s, the learners' too) "
             "found from the learner's "
             "state (the expert's re-solve followed with its feedback law, clipped, or the "
             "learner's own rest), over `J*` (`A(0) = J*`, `A(N) = J`); regret: the share of "
             "`J - J*` by which `A` rose in that part of the horizon. Free `A`: the same with "
             "the re-solve's unbounded optimum (the lower bound iLQR gives); the peak is that "
             "re-solve's largest action.",
             "", "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    rows = []
    found: dict[str, tuple[float, dict]] = {}
    k90 = round(0.9 * n)
    for ep in episodes:
        task = Task.from_dict(ep["task"], params)
        run = dagger.learner_episode(policy, task, env_cfg, ep["seed"])
        plan = dagger.solve_plan((task, params)).solution(params)
        states = np.asarray(run.observations)[:, :9]
        stage = -np.asarray(run.rewards, dtype=np.float64)
        res = achievable(task, params, plan, states, np.asarray(run.actions, np.float64),
                         stage, bound)
        free = res["free"]
        if args.store and np.nanmin(free) < ep["optimal_cost"] * (1 - LOWER_TOL):
            _, J = polish(task, params, res["controls"])
            print(f"{ep['id']}: min A {np.nanmin(free):.10g}, polished {J:.10g}, stored "
                  f"{ep['optimal_cost']:.10g}", flush=True)
            found[ep["id"]] = (J, ep["task"])
        a = res["bounded"] / ep["optimal_cost"]
        ratio = a[-1] if len(stage) == n else float("nan")
        at = [a[round(f * n)] for f in STEPS]
        regret = ratio - a[0]
        spans = [(a[round(hi * n)] - a[round(lo * n)]) / regret if regret > 0 else float("nan")
                 for lo, hi in SPANS]
        tail = (free[k90] / ep["optimal_cost"], res["peak"][k90])
        rows.append((ratio, *at, *spans, *tail))
        cells = ([ep["id"], f"{ep['optimal_cost']:.3g}", f"{ratio:.4g}"]
                 + [f"{v:.4g}" for v in at] + [f"{v:.2f}" for v in spans]
                 + [f"{tail[0]:.4g}", f"{tail[1]:.3g}"])
        lines.append("| " + " | ".join(cells) + " |")
        print(" ".join(cells), flush=True)
    med = np.nanmedian(np.array(rows), axis=0)
    j = 1 + len(STEPS) + len(SPANS)
    lines += ["", "Medians over the instances: J/J* " + f"{med[0]:.4g}; A/J* " + ", ".join(
        f"{v:.4g} at {int(100 * f)} %" for f, v in zip(STEPS, med[1:1 + len(STEPS)]))
        + "; share of the regret " + ", ".join(
        f"{v:.2f} in {int(100 * lo)}-{int(100 * hi)} %"
        for (lo, hi), v in zip(SPANS, med[1 + len(STEPS):j]))
        + f"; free A/J* at 90 % {med[j]:.4g}, the re-solve's peak action there "
        f"{med[j + 1]:.3g} N·m/s."]
    print(lines[-1])
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")
    source = (f"ipopt:from the {args.model.split('/')[-1]} episode with the expert's re-solve "
              "of the rest at its lowest A(k) (L-BFGS, IPOPT)")
    for path in args.store:
        suite_file = json.loads(Path(path).read_text())
        same = {ep["id"]: (found[ep["id"]][0], source) for ep in suite_file["episodes"]
                if ep["id"] in found and ep["task"] == found[ep["id"]][1]}
        changed = store_lower_optimum(suite_file, same)
        if changed:
            write_json(path, suite_file)
        print(f"{path}: lower J* stored on {changed}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
