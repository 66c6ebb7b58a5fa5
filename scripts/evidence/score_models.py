"""Saved imitation models of one task scored on the suite, per model and pooled over them.

    python scripts/evidence/score_models.py --task obstacle --models M0.pt M1.pt M2.pt
        [--out results/FILE.md]

Each model (a :class:`arm_env.train.bc.BCPolicy` file, e.g. one per training seed) drives the
task's instances of the current suite on the nominal track, as ``arm-rod dagger`` scores its
models (:func:`arm_env.train.dagger.evaluate_policy`, the current stored ``J*``); printed per
model the geometric median ``J / J*`` and success, and pooled over the models (as runs) the
same with 95 % stratified bootstrap intervals (:func:`arm_env.train.metrics.aggregate`).
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger, metrics
    from arm_env.train.bc import BCPolicy
    from arm_env.train.common import write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True, choices=TASK_NAMES)
    ap.add_argument("--models", nargs="+", required=True)
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()

    suite, episodes, refs, _ = dagger.task_suite(args.task)
    lines = [f"# {args.task}: {len(args.models)} models on {len(episodes)} suite instances "
             "(nominal, current J*)", "",
             f"Command: `python scripts/evidence/score_models.py --task {args.task} --models "
             f"{' '.join(args.models)}`", "", "| model | median J/J* | success % |",
             "|---|---|---|"]
    ratios, succ = [], []
    for path in args.models:
        ev = dagger.evaluate_policy(BCPolicy.load(path), suite, episodes, refs)
        ratios.append(ev["ratios"])
        succ.append(ev["successes"])
        lines.append(f"| {path} | {ev['median_ratio']:.4g} | {100 * ev['success_rate']:.0f} |")
        print(lines[-1], flush=True)
    agg = metrics.aggregate(np.array(ratios), np.array(succ), rng=0)
    lines += ["", f"Pooled over the {len(args.models)} models: median J/J* "
              f"{metrics.format_interval(agg['median_ratio'], *agg['median_ratio_ci'])}, "
              f"success {metrics.format_interval(agg['success'], *agg['success_ci'], scale=100)}"
              " %"]
    print(lines[-1])
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
