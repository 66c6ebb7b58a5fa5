"""How much of the mode-gated learner's gap is its gate? A probe (docs/imitation.md).

    python scripts/evidence/gate_oracle.py --model results/models/dagger/reach_point/\
mbcs-n4000-1000-s0.pt [--task reach_point] [--pool 4000] [--demos 1000] [--seed 0]
        [--modes 8] [--out results/gate_oracle.md]

The mode-gated learner (``arm-rod dagger --methods mbcs``) picks a mode per episode with its
gate and follows the policy of that mode. On each of the suite's instances of the task this
probe runs the model three ways, nominal track, scored like the imitation runs:

* **gate**: as trained (the model's own gate picks the mode);
* **expert's mode**: the mode forced to that of the expert's plan of the instance (the
  nearest mode centre, the mean path signature of a mode's training plans, to the plan's
  :func:`~arm_env.train.modes.path_signature`);
* **best mode**: every mode forced in turn, the lowest ``J / J*`` kept (an upper bound on
  what a better gate could give the same per-mode policy).

The model's training plans and modes are recomputed as ``arm-rod dagger`` computed them
(plans ``seed * demos .. + demos - 1`` of the pool, k-means of ``--modes`` with the seed), so
``--pool``, ``--demos``, ``--seed`` and ``--modes`` must be the run's.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np


def main() -> int:
    from arm_env.tasks import TASK_NAMES, Task
    from arm_env.train import dagger
    from arm_env.train.common import write_text
    from arm_env.train.modes import ForcedGate, nearest_mode

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--task", default="reach_point", choices=TASK_NAMES)
    ap.add_argument("--pool", type=int, default=4000)
    ap.add_argument("--demos", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", type=int, default=8)
    ap.add_argument("--cache", default="results/models/dagger/plans")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()

    try:
        policy = dagger.load_gated(args.model)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    gate = policy.gate
    suite, episodes, refs, params = dagger.task_suite(args.task)
    try:
        _, labels, centres = dagger.run_modes(policy, args.task, args.pool, args.demos,
                                                 args.seed, args.modes, params, args.cache)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    m = len(centres)

    def run(ep: dict[str, Any], mode: int | None) -> tuple[float, bool, int]:
        forced = ForcedGate(gate, mode)
        policy.gate = forced
        ev = dagger.evaluate_policy(policy, suite, [ep], refs)
        policy.gate = gate
        return float(ev["ratios"][0]), bool(ev["successes"][0]), forced.picked[0]

    rows = []
    for ep in episodes:
        task = Task.from_dict(ep["task"], params)
        plan = dagger.solve_plan((task, params))
        expert_mode = nearest_mode(centres, plan.states)[0]
        g_ratio, g_succ, g_mode = run(ep, None)
        forced = [run(ep, c) for c in range(m)]
        best = int(np.argmin([f[0] for f in forced]))
        rows.append({"id": ep["id"], "gate_mode": g_mode, "expert_mode": expert_mode,
                     "plan_ratio": plan.cost / -refs[ep["id"]]["optimal_return"],
                     "gate": (g_ratio, g_succ), "expert": forced[expert_mode][:2],
                     "best_mode": best, "best": forced[best][:2]})
        print(f"{ep['id']}: gate mode {g_mode} ({g_ratio:.3g}, {g_succ}), expert mode "
              f"{expert_mode} ({forced[expert_mode][0]:.3g}, {forced[expert_mode][1]}), "
              f"best mode {best} ({forced[best][0]:.3g}, {forced[best][1]})", flush=True)

    def summary(key: str) -> str:
        r = np.array([row[key][0] for row in rows])
        s = np.array([row[key][1] for row in rows])
        return f"median J/J* {np.median(r):.3g}, success {100 * s.mean():.0f} %"

    agree = sum(row["gate_mode"] == row["expert_mode"] for row in rows)
    lines = [f"# Gate oracle: {Path(args.model).name} on {args.task} ({len(rows)} suite "
             "instances, nominal)", "",
             f"Command: `python scripts/evidence/gate_oracle.py --model {args.model} --task "
             f"{args.task} --pool {args.pool} --demos {args.demos} --seed {args.seed} "
             f"--modes {args.modes}`", "",
             f"- gate (as trained): {summary('gate')}",
             f"- mode forced to the expert plan's: {summary('expert')}",
             f"- best of the {m} modes per instance: {summary('best')}",
             f"- the gate picks the expert plan's mode on {agree} of {len(rows)}", "",
             "| instance | expert plan J/J* | expert mode | gate mode | gate J/J* | "
             "expert-mode J/J* | best mode | best J/J* |", "|---" * 8 + "|"]
    for row in rows:
        def cell(v: tuple[float, bool]) -> str:
            return f"{v[0]:.3g}{'' if v[1] else ' (fail)'}"
        lines.append(f"| {row['id']} | {row['plan_ratio']:.3g} | {row['expert_mode']} | "
                     f"{row['gate_mode']} | {cell(row['gate'])} | {cell(row['expert'])} | "
                     f"{row['best_mode']} | {cell(row['best'])} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
