r"""Where random obstacles go: on a cheap approximation of the barrier-free optimal path.

An obstacle tests what it names only if the optimal movement *without* it would pass through
it. The straight segment from the start gripper to the target is a poor guess of that path:
the optimum of a point task (``reach_point``, i.e. the obstacle task with ``w1 = 0``) swings
the gripper in a curve that, seen from the start, bulges to the *right* of the segment (away
from the shoulder) by up to a quarter of its length, so an obstacle centred on the segment is
often missed by tens of centimetres. Joint-space interpolations (minimum-jerk to an IK posture
of the target, or the LQ warm start's path) are no better: the optimum ends in a posture far
from either IK branch and whips its segments (``scripts/obstacle_relevance.py`` compares them;
``results/obstacle_relevance.md`` has the numbers).

**The approximation** (:func:`approximate_path`). With ``s`` the start gripper, ``d = e_final
- s``, ``L = |d|`` and ``n`` the unit normal to the left of ``d``, the point at fraction ``u``
of the way is

    p(u) = s + u d + 4 u (1 - u) c L n,

a parabola over the segment whose bulge ``c`` (the offset at ``u = 1/2`` in units of ``L``;
negative: to the right) is a polynomial in the target's polar angle ``phi``, its distance
``rho`` from the shoulder in units of the reach, and the start angles ``theta_i``
(:func:`bulge_features`, 16 terms), least-squares fitted (3-MAD trimmed, weighted by ``L``) to
barrier-free optima saved by ``scripts/obstacle_relevance.py --save`` (``--fit`` prints the
coefficients). The features are clipped to the domain the fits saw (:data:`FEATURE_DOMAIN`),
so other targets or starts get the nearest calibrated bulge; the fits are for the default arm
(``ArmParams()``), for other arms the bulge is a heuristic. Two fits:

* :data:`BULGE_COEF`: to 200 optima (seed 10) of the expert's standard search, with
  cross-starts; the ``"path"`` placement (an earlier distribution) uses it;
* :data:`BULGE_COEF_WIDE`: to 200 optima (seeds 0 and 1) of the expert's wide search
  (``solve_expert`` default since it found lower ``J*``), with cross-starts; ``"approach"``.
  The wide search found lower ``J*`` on about half of the targets above the horizontal, and
  there its optimum is straighter: with the first fit only 62-69 % of the ``"path"`` obstacles
  lie on it.

What no single predicted path catches are optima of other families, near-equal in cost and not
predictable from the start or the target: a straighter path for targets above the horizontal
(at ``rho`` beyond about 0.55 more often), for targets above the shoulder a path passing it on
its left, and near the full reach at ``phi ~ -20 deg`` one that first swings back. Near the
target these families converge (they all end there), so ``"approach"`` puts the obstacle on
the last part of the way.

**The distributions** (:func:`place_obstacle`, :data:`PLACEMENTS`). Centre ``p(u)`` with no
offset across the path, redrawn until the start gripper and the target are at least
``r + reach / 30`` (:data:`CLEARANCE`, 0.1 m) outside the circle; two ``rng.uniform`` draws
per try (as the straight-segment placement had), some 50 us, nothing from the expert.

* ``"close"`` (the default of ``sample_task``: evaluation suite v3, the RL ids): as
  ``"approach"`` below, closer to the target and larger: radius ``r ~ U(1/12, 1/9)`` times
  the reach (:data:`CLOSE_RADIUS`, 0.25-0.33 m), ``delta ~ U(0, 1/40)`` times the reach
  (:data:`CLOSE_APPROACH`, 0-0.075 m), so the edge lies 0.1-0.175 m before the target along
  the segment. Chosen on the barrier-free optima saved by the ``"approach"`` check (seed 2):
  re-placing the obstacles of those 100 instances (40 draws each), they are entered with
  probability 93 % (``"approach"``: 88 %); a smaller ``delta`` alone gave 91-93 %, a larger
  radius alone 90-91 %, and no change of the bulge helped (the misses are optima of the other
  families, which arrive at the target from directions up to 110 degrees apart;
  ``scripts/evidence/placement_variants.py``). Checked on a seed used for neither choice nor
  fit (``scripts/obstacle_relevance.py --seed 3``): entered on 93 of 100.
* ``"approach"`` (suite v2, the retired ``-v0`` obstacle ids): radius ``r ~ U(1/15, 1/10)``
  times the reach (:data:`RADIUS`, 0.2-0.3 m for the default arm),
  ``delta ~ U(1/60, 1/15)`` times the reach (:data:`APPROACH`, 0.05-0.2 m),
  ``u = max(0.4, 1 - (r + reach / 30 + delta) / L)`` (:data:`FRACTION_MIN`): the circle's
  edge lies ``delta`` beyond the least clearance from the target (so 0.15-0.3 m from it),
  measured along the segment, or the centre at 40 % of the way on short segments; bulge
  :data:`BULGE_COEF_WIDE`. Draws: ``r``, then ``delta``. Cross-checked between the two fit
  seeds (fit on one, count on the other), the barrier-free optimum enters 92 % of these
  obstacles; with the centre at ``u ~ U(0.4, 0.7)`` of the way instead, 83-86 %.
* ``"path"`` (the earlier fit; kept so that its results regenerate): ``u ~ U(0.4, 0.5)``
  (:data:`FRACTION`), bulge :data:`BULGE_COEF`. Draws: ``u``, then ``r``.

``results/obstacle_relevance.md`` measures how often the barrier-free optimum enters the
obstacle and how much the obstacle raises ``J*``: with ``"close"`` on 100 instances of a seed
used neither by the fit nor by the choice of the ranges, it enters 93 % (100 % of those with
the target below 30 degrees; the misses are targets above it, whose optimum may pass the
shoulder on its left) and the median ``J*`` increase is 44 %; with ``"approach"``
(``results/obstacle_relevance.approach.md``, another seed) 89 % and 35 %.
"""

from __future__ import annotations

import math

import numpy as np

from arm_env.params import ArmParams

PLACEMENTS = ("close", "approach", "path")
FRACTION = (0.4, 0.5)  # "path": u ~ U(FRACTION), how far along the path the centre lies
FRACTION_MIN = 0.4  # "close", "approach": the centre at least this far along the path
APPROACH = (1.0 / 60.0, 1.0 / 15.0)  # "approach": delta ~ U(APPROACH) * reach
RADIUS = (1.0 / 15.0, 1.0 / 10.0)  # "approach", "path": r ~ U(RADIUS) * reach
CLOSE_APPROACH = (0.0, 1.0 / 40.0)  # "close": delta ~ U(CLOSE_APPROACH) * reach
CLOSE_RADIUS = (1.0 / 12.0, 1.0 / 9.0)  # "close": r ~ U(CLOSE_RADIUS) * reach
CLEARANCE = 1.0 / 30.0  # start gripper and target at least r + CLEARANCE * reach from the centre
MAX_DRAWS = 1000


class PlacementError(ValueError):
    """No obstacle fits between a start gripper and a target (they are too close for the
    circle and its clearances); :func:`arm_env.tasks.sample_task` then redraws the target."""

# Domain of the calibration instances (sample_task's start and target distribution): phi [rad],
# rho = |target| / reach, theta_1..3 [rad]. Features are clipped to it.
FEATURE_DOMAIN = ((-math.pi / 3, math.pi / 2), (0.4, 0.9), (-1.6, -1.2), (-1.6, -1.2),
                  (-1.6, -1.2))
FEATURE_NAMES = ("1", "phi", "rho", "phi^2", "phi rho", "rho^2", "phi^3", "phi^2 rho",
                 "phi rho^2", "rho^3", "th1", "th2", "th3", "phi th1", "phi th2", "phi th3")
# "path": fitted by `python scripts/obstacle_relevance.py --fit fit10.npz` to the barrier-free
# optima of `python scripts/obstacle_relevance.py --n 200 --seed 10 --save fit10.npz` (standard
# expert search; its obstacles placed with a first fit to the expert's optima of the same
# instances).
BULGE_COEF = np.array([
    -2.947944e-02,  # 1
    -2.259432e-01,  # phi
    +1.630372e+00,  # rho
    +9.518765e-02,  # phi^2
    +3.166988e-01,  # phi rho
    -2.329421e+00,  # rho^2
    -9.138581e-03,  # phi^3
    -1.434758e-01,  # phi^2 rho
    -2.778525e-01,  # phi rho^2
    +1.200895e+00,  # rho^3
    +1.520789e-01,  # th1
    +8.482318e-02,  # th2
    +1.144292e-01,  # th3
    -2.902860e-03,  # phi th1
    -3.375984e-02,  # phi th2
    -2.160700e-02,  # phi th3
])
# "approach": fitted by `python scripts/obstacle_relevance.py --fit seed0.npz seed1.npz` to the
# barrier-free optima of `--n 100 --seed 0 --placement path --save seed0.npz` and of seed 1
# (wide expert search).
BULGE_COEF_WIDE = np.array([
    +5.026500e-02,  # 1
    -1.220426e-01,  # phi
    +5.646885e-01,  # rho
    +2.402750e-01,  # phi^2
    -3.262702e-02,  # phi rho
    -4.501539e-01,  # rho^2
    +4.829197e-03,  # phi^3
    -4.476393e-01,  # phi^2 rho
    +1.275753e-01,  # phi rho^2
    +3.755806e-01,  # rho^3
    +3.872421e-02,  # th1
    +8.270298e-02,  # th2
    +1.638206e-01,  # th3
    -2.809308e-02,  # phi th1
    -8.524457e-03,  # phi th2
    -6.589587e-03,  # phi th3
])
COEFS = {"close": BULGE_COEF_WIDE, "approach": BULGE_COEF_WIDE, "path": BULGE_COEF}
# (radius range, delta range) of the placements that end on the approach (u from delta)
ON_APPROACH = {"close": (CLOSE_RADIUS, CLOSE_APPROACH), "approach": (RADIUS, APPROACH)}



def start_gripper(params: ArmParams, x_start) -> np.ndarray:
    """Gripper ``e^3`` (2.1) of the start posture, ``(2,)``."""
    th = np.asarray(x_start, dtype=np.float64)[:3]
    l = np.asarray(params.lengths)
    return np.array([float(l @ np.cos(th)), float(l @ np.sin(th))])


def bulge_features(params: ArmParams, x_start, target) -> np.ndarray:
    """The 16 terms :data:`FEATURE_NAMES` of the bulge polynomial (features clipped to
    :data:`FEATURE_DOMAIN`)."""
    reach = sum(params.lengths)
    tx, ty = float(target[0]), float(target[1])
    th = np.asarray(x_start, dtype=np.float64)[:3]
    raw = (math.atan2(ty, tx), math.hypot(tx, ty) / reach, float(th[0]), float(th[1]),
           float(th[2]))
    phi, rho, t1, t2, t3 = (min(hi, max(lo, v)) for v, (lo, hi) in zip(raw, FEATURE_DOMAIN))
    return np.array([1.0, phi, rho, phi * phi, phi * rho, rho * rho, phi ** 3, phi * phi * rho,
                     phi * rho * rho, rho ** 3, t1, t2, t3, phi * t1, phi * t2, phi * t3])


def bulge(params: ArmParams, x_start, target, coef: np.ndarray | None = None) -> float:
    """Bulge ``c`` of the approximate path (module docstring); ``coef`` defaults to
    :data:`BULGE_COEF`."""
    coef = BULGE_COEF if coef is None else np.asarray(coef, dtype=np.float64)
    return float(bulge_features(params, x_start, target) @ coef)


def approximate_path(params: ArmParams, x_start, target, u,
                     coef: np.ndarray | None = None) -> np.ndarray:
    """Points ``p(u)`` (module docstring) of the approximate barrier-free optimal gripper path.

    Args:
        params: arm parameters (lengths).
        x_start: start state (9) or angles (3).
        target: gripper target ``(x, y)`` [m].
        u: fraction(s) of the way, scalar or array.
        coef: bulge coefficients (default :data:`BULGE_COEF`).

    Returns:
        ``(..., 2)`` points [m], one per ``u``.
    """
    s = start_gripper(params, x_start)
    d = np.asarray(target, dtype=np.float64) - s
    length = math.hypot(d[0], d[1])
    normal = np.array([-d[1], d[0]]) / length if length > 0 else np.zeros(2)
    c = bulge(params, x_start, target, coef)
    u = np.asarray(u, dtype=np.float64)[..., None]
    return s + u * d + (4.0 * u * (1.0 - u) * c * length) * normal


def place_obstacle(params: ArmParams, x_start, target, rng: np.random.Generator,
                   max_draws: int = MAX_DRAWS,
                   placement: str = "close") -> tuple[float, float, float]:
    """Draw an obstacle ``(cx, cy, r)`` on the approximate barrier-free optimal path.

    Args:
        params: arm parameters.
        x_start: start state (9) or angles (3).
        target: gripper target ``(x, y)`` [m].
        rng: the random generator (two draws per try).
        max_draws: tries before giving up.
        placement: ``"close"`` (the default of :func:`arm_env.tasks.sample_task`, suite
            v3), ``"approach"`` (suite v2) or ``"path"`` (an earlier fit), module docstring.

    Raises:
        ValueError: an unknown ``placement``.
        PlacementError: no draw in ``max_draws`` leaves the start and the target
            ``r + reach / 30`` clear.
    """
    if placement not in COEFS:
        raise ValueError(f"unknown placement {placement!r}; choose one of {list(PLACEMENTS)}")
    reach = sum(params.lengths)
    s = start_gripper(params, x_start)
    t = np.asarray(target, dtype=np.float64)
    d = t - s
    length = math.hypot(d[0], d[1])
    nx, ny = (-d[1] / length, d[0] / length) if length > 0 else (0.0, 0.0)
    c = bulge(params, x_start, target, COEFS[placement]) * length
    margin = CLEARANCE * reach
    for _ in range(max_draws):
        if placement == "path":
            u = rng.uniform(*FRACTION)
            r = rng.uniform(*RADIUS) * reach
        else:
            radius, approach = ON_APPROACH[placement]
            r = rng.uniform(*radius) * reach
            delta = rng.uniform(*approach) * reach
            u = max(FRACTION_MIN, 1.0 - (r + margin + delta) / length) if length > 0 else 0.5
        w = 4.0 * u * (1.0 - u) * c
        cx, cy = s[0] + u * d[0] + w * nx, s[1] + u * d[1] + w * ny
        if (math.hypot(s[0] - cx, s[1] - cy) > r + margin
                and math.hypot(t[0] - cx, t[1] - cy) > r + margin):
            return float(cx), float(cy), float(r)
    raise PlacementError(f"could not place an obstacle between the start gripper "
                         f"{(float(s[0]), float(s[1]))} and the target "
                         f"{(float(t[0]), float(t[1]))} in {max_draws} draws")
