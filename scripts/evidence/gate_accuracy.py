"""How well can the mode gate predict a plan's mode? A probe (docs/imitation.md).

    python scripts/evidence/gate_accuracy.py [--task obstacle] [--pool 4000] [--seed 1]
        [--modes 8] [--steps 1000 3000 10000 30000] [--out results/gate_accuracy_obstacle.md]

The mode-gated learner (``arm-rod dagger --methods mbcs``) labels its plans with the k-means
modes of their paths (:func:`arm_env.train.modes.mode_labels`, seeded by the run's seed) and
fits a gate (:class:`arm_env.train.modes.ModeGate`, the run's 256x256 MLP) from each plan's
first observation to its mode. This probe holds 500 of the ``--pool`` cached plans out, fits
the gate on the others for each of ``--steps`` Adam steps, and prints its accuracy on the
training plans and on the held-out ones.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> int:
    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger
    from arm_env.train.common import write_text
    from arm_env.train.modes import ModeGate, mode_labels

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="obstacle", choices=TASK_NAMES)
    ap.add_argument("--pool", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--modes", type=int, default=8)
    ap.add_argument("--steps", type=int, nargs="+", default=[1000, 3000, 10000, 30000])
    ap.add_argument("--held-out", type=int, default=500)
    ap.add_argument("--cache", default="results/models/dagger/plans")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()
    if not 0 < args.held_out < args.pool:
        raise SystemExit("need 0 < --held-out < --pool")

    _, _, _, params = dagger.task_suite(args.task)
    plans = dagger.expert_plans(args.task, args.pool, params, args.cache, progress=False)
    labels, m = mode_labels(np.stack([p.states for p in plans]), args.modes, args.seed)
    first = dagger.first_observations(plans, params.n_steps)
    perm = np.random.default_rng(0).permutation(len(first))
    test, train = perm[:args.held_out], perm[args.held_out:]
    lines = [f"# Gate accuracy: {args.task}, {args.pool} plans, {m} modes (seed {args.seed})",
             "", f"Command: `python scripts/evidence/gate_accuracy.py --task {args.task} "
             f"--pool {args.pool} --seed {args.seed} --modes {args.modes} --steps "
             f"{' '.join(map(str, args.steps))}`", "",
             f"Mode sizes: {np.bincount(labels, minlength=m).tolist()}; {len(train)} plans "
             f"to fit, {len(test)} held out.", "",
             "| gate Adam steps | training accuracy | held-out accuracy | fit s |",
             "|---|---|---|---|"]
    for steps in args.steps:
        t0 = time.perf_counter()
        gate = ModeGate.fit(first[train], labels[train], m, args.seed, (256, 256), steps=steps)
        acc_train = float((gate.modes(first[train]) == labels[train]).mean())
        acc_test = float((gate.modes(first[test]) == labels[test]).mean())
        lines.append(f"| {steps} | {acc_train:.3f} | {acc_test:.3f} | "
                     f"{time.perf_counter() - t0:.0f} |")
        print(lines[-1], flush=True)
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
