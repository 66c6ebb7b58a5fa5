"""Speed of the imitation fit's Adam steps (``arm_env.train.dagger.fit``) behind each feature
layer: the layer evaluated once over the data (``dagger.fixed_inputs``, what the fit does)
against the layer run inside every step (the reference, the fit before it: the network's
state Jacobian for the Sobolev term taken through the layer by ``torch.func.jacrev`` at each
step), in the same process.

The data are the expert plans of ``--plans`` training instances of ``--task`` (the imitation
runs' cache, solved if missing), with an 8-mode one-hot as the mode-gated learner reads it;
the default network (256 x 256), batch 512, the Sobolev term on the first 64 samples.
Each path is fitted for ``--steps`` and ``5 * --steps`` Adam steps; the per-step time is the
difference over the extra steps, the fixed time (data preparation, the layer over the data)
what is left. Printed per feature kind: both per-step times, their ratio, the fixed times,
and how far the two fits' actions on the data are apart (the same seed, minibatches and
initialization: the paths differ by rounding only).

    python benchmarks/fit_steps.py                    # writes results/fit_steps.md
    python benchmarks/fit_steps.py --steps 10 --out ''   # shorter, prints only
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import tee_report  # noqa: E402

KINDS = ("none", "time_to_go", "terminal_accel")


def timed_fit(x, act, gains, kind: str, steps: int, per_step_layer: bool):
    """``(wall seconds, policy)`` of one fit; ``per_step_layer``: the reference path."""
    from arm_env.train import dagger

    cfg = dagger.ImitationConfig(task="reach_speed", steps=steps, features=kind).validate()
    original = dagger.fixed_inputs
    if per_step_layer:  # the network as a whole, its Jacobian through the layer each step
        dagger.fixed_inputs = lambda net, z, has_features, jacobian: (net, z, None)
    try:
        t0 = time.perf_counter()
        policy = dagger.fit(x, act, cfg, seed=0, bound=1e3, meta={"dt": 0.01}, gains=gains)
        return time.perf_counter() - t0, policy
    finally:
        dagger.fixed_inputs = original


def run(task: str, plans: int, steps: int) -> None:
    import torch

    from arm_env.params import ArmParams
    from arm_env.train.dagger import expert_plans, plan_data

    torch.set_num_threads(1)
    params = ArmParams(dt=0.01, horizon=1.0)
    cache = ROOT / "results/models/dagger/plans"
    found = expert_plans(task, plans, params, cache, progress=False)
    obs, act, gains = plan_data(found, params)
    onehot = np.eye(8, dtype=np.float32)[np.arange(len(obs)) // params.n_steps % 8]
    x = np.concatenate([obs, onehot], axis=1)
    print(f"{task}: {plans} plans, {len(x)} samples, {x.shape[1]} inputs; fits of {steps} "
          f"and {5 * steps} Adam steps; torch 1 thread\n")
    timed_fit(x, act, gains, "none", 5, False)  # warm-up
    print("| features | reference [ms/step] | once over the data [ms/step] | speed-up | "
          "fixed: reference, once [s] | max action difference / action std |")
    print("|---|---|---|---|---|---|")
    for kind in KINDS:
        per, fixed, acts = {}, {}, {}
        for path in (True, False):
            short, _ = timed_fit(x, act, gains, kind, steps, path)
            long, policy = timed_fit(x, act, gains, kind, 5 * steps, path)
            per[path] = (long - short) / (4 * steps)
            fixed[path] = short - steps * per[path]
            acts[path] = policy.predict(x[:2000])[0]
        diff = float(np.max(np.abs(acts[True] - acts[False])) / act.std())
        print(f"| {kind} | {per[True] * 1e3:.1f} | {per[False] * 1e3:.1f} | "
              f"{per[True] / per[False]:.2f} | {fixed[True]:.1f}, {fixed[False]:.1f} | "
              f"{diff:.1e} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="reach_speed", choices=("reach_point", "reach_speed"),
                        help="the task whose plans are the data")
    parser.add_argument("--plans", type=int, default=200, help="expert plans (1..4000)")
    parser.add_argument("--steps", type=int, default=50, help="Adam steps of the short fit")
    parser.add_argument("--out", default="results/fit_steps.md",
                        help="Markdown report ('' to print only)")
    args = parser.parse_args()
    if not 1 <= args.plans <= 4000:
        parser.error(f"--plans must be in [1, 4000], got {args.plans}")
    if not 1 <= args.steps <= 10_000:
        parser.error(f"--steps must be in [1, 10000], got {args.steps}")
    with tee_report(args.out or None, "Imitation fit: the feature layer once or in every step"):
        run(args.task, args.plans, args.steps)


if __name__ == "__main__":
    main()
