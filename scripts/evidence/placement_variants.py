"""How often would other obstacle placements be entered by the same barrier-free optima?

The barrier-free optimum of an obstacle instance (``reach_point`` with its start and target)
does not depend on where the obstacle is, so the optimal gripper paths saved by one run of
``scripts/obstacle_relevance.py --save RUN.npz`` score any placement rule without a solve:
for each saved instance, draw the obstacle ``--draws`` times by the rule (radius, then the
distance ``delta`` of its edge beyond the least clearance from the target, centre on the
approximate path as :func:`arm_env.placement.place_obstacle` puts it) and count the draws
that the saved path enters. Prints, per rule, the mean probability of entering and the
number of instances entered on more than half of the draws.

This chose the ``"close"`` placement on the paths of the ``"approach"`` check (seed 2); it is
in-sample there, and ``scripts/obstacle_relevance.py --seed 3`` is the held-out check.

    python scripts/obstacle_relevance.py --n 100 --seed 2 --placement approach \\
        --save approach2.npz                       # about 50 min on 2 cores
    python scripts/evidence/placement_variants.py approach2.npz
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from arm_env import placement as pl
from arm_env.params import ArmParams

PARAMS = ArmParams()
REACH = sum(PARAMS.lengths)
# (name, radius range, delta range), in units of the reach
RULES = [
    ("approach (suite v2)", pl.RADIUS, pl.APPROACH),
    ("delta U(0, 1/30)", pl.RADIUS, (0.0, 1 / 30)),
    ("delta U(0, 1/60)", pl.RADIUS, (0.0, 1 / 60)),
    ("radius U(1/12, 1/8)", (1 / 12, 1 / 8), pl.APPROACH),
    ("radius U(1/10, 1/8)", (1 / 10, 1 / 8), pl.APPROACH),
    ("radius U(1/12, 1/9), delta U(0, 1/30)", (1 / 12, 1 / 9), (0.0, 1 / 30)),
    ("close: radius U(1/12, 1/9), delta U(0, 1/40)", pl.CLOSE_RADIUS, pl.CLOSE_APPROACH),
    ("radius U(1/12, 1/8), delta U(0, 1/40)", (1 / 12, 1 / 8), (0.0, 1 / 40)),
]


def centre(x_start: np.ndarray, target: np.ndarray, r: float, delta: float
           ) -> np.ndarray | None:
    """The obstacle centre of one draw (``None`` if start or target is not clear)."""
    s = pl.start_gripper(PARAMS, x_start)
    d = target - s
    length = math.hypot(*d)
    n = np.array([-d[1], d[0]]) / length
    c = pl.bulge(PARAMS, x_start, target, pl.BULGE_COEF_WIDE) * length
    margin = pl.CLEARANCE * REACH
    u = max(pl.FRACTION_MIN, 1.0 - (r + margin + delta) / length)
    p = s + u * d + 4.0 * u * (1.0 - u) * c * n
    if math.hypot(*(s - p)) <= r + margin or math.hypot(*(target - p)) <= r + margin:
        return None
    return p


def entered(run: dict[str, np.ndarray], radius: tuple[float, float],
            approach: tuple[float, float], draws: int, rng: np.random.Generator
            ) -> np.ndarray:
    """Per instance, the fraction of ``draws`` obstacles its barrier-free path enters."""
    paths = run["path_free"].astype(np.float64)
    out = np.empty(len(paths))
    for i, path in enumerate(paths):
        hits = 0
        for _ in range(draws):
            for _ in range(pl.MAX_DRAWS):
                r = rng.uniform(*radius) * REACH
                p = centre(run["x_start"][i], run["target"][i], r,
                           rng.uniform(*approach) * REACH)
                if p is not None:
                    break
            else:
                raise ValueError(f"instance {i}: no clear draw in {pl.MAX_DRAWS}")
            hits += bool(np.min(np.hypot(*(path - p).T)) < r)
        out[i] = hits / draws
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path, help="a run saved by obstacle_relevance.py --save")
    ap.add_argument("--draws", type=int, default=40, help="obstacles per instance (40)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    if args.draws < 1:
        ap.error("--draws must be >= 1")
    with np.load(args.run, allow_pickle=False) as f:
        run = {k: f[k] for k in ("x_start", "target", "path_free")}
    rng = np.random.default_rng(args.seed)
    n = len(run["target"])
    print(f"{n} barrier-free optima from {args.run}, {args.draws} draws per instance\n")
    print("| placement | P(enter), mean | instances entered on > half the draws |")
    print("|---|---|---|")
    for name, radius, approach in RULES:
        frac = entered(run, radius, approach, args.draws, rng)
        print(f"| {name} | {frac.mean():.3f} | {int((frac > 0.5).sum())} of {n} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
