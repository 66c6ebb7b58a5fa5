"""Saved imitation models of one task scored on the suite, per model and pooled over them.

    python scripts/evidence/score_models.py --task obstacle --models M0.pt M1.pt M2.pt
        [--ensemble] [--out results/FILE.md]

Each model (a :class:`arm_env.train.bc.BCPolicy` file, e.g. one per training seed) drives the
task's instances of the current suite on the nominal track, as ``arm-rod dagger`` scores its
models (:func:`arm_env.train.dagger.evaluate_policy`, the current stored ``J*``); printed per
model the geometric median ``J / J*`` and success, and pooled over the models (as runs) the
same with 95 % stratified bootstrap intervals (:func:`arm_env.train.metrics.aggregate`).
``--ensemble``: also the models together as one policy, the mean of their actions (each
mode-gated model picking its own mode), a row of its own after the pooled line.
"""

from __future__ import annotations

import argparse

import numpy as np


class MeanPolicy:
    """The mean action of several policies (``predict`` as stable-baselines3's; ``state``
    the list of the members' states, e.g. a mode-gated model's modes)."""

    def __init__(self, members: list) -> None:
        self.members = members

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        states = state if state is not None else [None] * len(self.members)
        acts, new = [], []
        for member, st in zip(self.members, states):
            act, st = member.predict(observation, state=st, episode_start=episode_start)
            acts.append(act)
            new.append(st)
        return np.mean(acts, axis=0).astype(np.float32), new


def main() -> int:
    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger, metrics
    from arm_env.train.bc import BCPolicy
    from arm_env.train.common import write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", required=True, choices=TASK_NAMES)
    ap.add_argument("--models", nargs="+", required=True)
    ap.add_argument("--ensemble", action="store_true",
                    help="also score the models' mean action as one policy")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()

    suite, episodes, refs, _ = dagger.task_suite(args.task)
    lines = [f"# {args.task}: {len(args.models)} models on {len(episodes)} suite instances "
             "(nominal, current J*)", "",
             f"Command: `python scripts/evidence/score_models.py --task {args.task} --models "
             f"{' '.join(args.models)}{' --ensemble' if args.ensemble else ''}`", "",
             "| model | median J/J* | success % |",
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
    if args.ensemble:
        ev = dagger.evaluate_policy(MeanPolicy([BCPolicy.load(p) for p in args.models]), suite,
                                    episodes, refs)
        lines += ["", "| ensemble (mean action of the models) | median J/J* | success % |",
                  "|---|---|---|",
                  f"| {len(args.models)} models | {ev['median_ratio']:.4g} | "
                  f"{100 * ev['success_rate']:.0f} |"]
        print(lines[-1])
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
