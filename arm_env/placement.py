r"""Where random obstacles go: on a cheap approximation of the barrier-free optimal path.

An obstacle tests what it names only if the optimal movement *without* it would pass through
it. The straight segment from the start gripper to the target is a poor guess of that path:
the optimum of a point task (``reach_point``, i.e. the obstacle task with ``w1 = 0``) swings
the gripper in a curve that, seen from the start, bulges to the *right* of the segment (away
from the shoulder) by up to a quarter of its length, so an obstacle centred on the segment is
often missed by tens of centimetres. Joint-space interpolations (quintic / minimum-jerk to an
IK posture of the target, or the LQ warm start's path) are no better: the optimum ends in a
posture far from either IK branch and whips its segments (``scripts/obstacle_relevance.py``
compares them; ``results/obstacle_relevance.md`` has the numbers).

**The approximation** (:func:`approximate_path`). With ``s`` the start gripper, ``d = e_final
- s``, ``L = |d|`` and ``n`` the unit normal to the left of ``d``, the point at fraction ``u``
of the way is

    p(u) = s + u d + 4 u (1 - u) c L n,

a parabola over the segment whose bulge ``c`` (the offset at ``u = 1/2`` in units of ``L``;
negative: to the right) is a polynomial in the target's polar angle ``phi``, its distance
``rho`` from the shoulder in units of the reach, and the start angles ``theta_i``
(:func:`bulge_features`, 16 terms), least-squares fitted (3-MAD trimmed, weighted by ``L``) to
the barrier-free optima of 200 random instances (coefficients :data:`BULGE_COEF`: ``python
scripts/obstacle_relevance.py --n 200 --seed 10 --save fit10.npz``, whose obstacles were placed
with a first fit to the expert's optima of the same instances, then ``--fit fit10.npz``). The
features are clipped to the domain the fit saw (:data:`FEATURE_DOMAIN`), so other targets or
starts get the nearest calibrated bulge; the fit is for the default arm (``ArmParams()``), for
other arms it is a heuristic.

On held-out instances the point at ``u = 1/2`` lies a median 4 cm from the true optimal path.
What no single predicted path catches are optima of another family, near-equal in cost and not
predictable from the start or the target: for targets at ``phi > 55 deg`` the optimum passes
the shoulder on its left on about a quarter of the instances (some 6 % of all), at
``phi > 30 deg`` a straighter path wins on a few more, and for some targets near the full reach
at ``phi ~ -20 deg`` it first swings back to the left (about 2 %). So the barrier-free optimum
found by the wide expert search enters 69 % of the obstacles placed here
(``results/obstacle_relevance.md``; 90 % with the first fit and the standard search), the most at
targets of small ``phi``.

**The distribution** (:func:`place_obstacle`): fraction ``u ~ U(0.4, 0.5)``
(:data:`FRACTION`), radius ``r ~ U(1/15, 1/10)`` times the reach (:data:`RADIUS`, 0.2-0.3 m for
the default arm), centre ``p(u)`` with no offset across the path; redrawn (both numbers) until
the start gripper and the target are at least ``r + reach / 30`` (:data:`CLEARANCE`, 0.1 m)
outside the circle. The first half of the middle is where the prediction is best: the path's
alternatives (above) drift further from it later, and early on the optimum's slow start is not
parabolic (on three sets of 100-200 instances a circle of radius 0.25 m at ``u`` catches the
optimum most often for ``u`` in 0.4-0.5). It consumes two ``rng.uniform`` draws per try (as
the straight-segment placement did), takes some 50 us and imports nothing from the expert.
"""

from __future__ import annotations

import math

import numpy as np

from arm_env.params import ArmParams

FRACTION = (0.4, 0.5)  # u ~ U(FRACTION): how far along the path the centre lies
RADIUS = (1.0 / 15.0, 1.0 / 10.0)  # r ~ U(RADIUS) * reach
CLEARANCE = 1.0 / 30.0  # start gripper and target at least r + CLEARANCE * reach from the centre
MAX_DRAWS = 1000

# Domain of the calibration instances (sample_task's start and target distribution): phi [rad],
# rho = |target| / reach, theta_1..3 [rad]. Features are clipped to it.
FEATURE_DOMAIN = ((-math.pi / 3, math.pi / 2), (0.4, 0.9), (-1.6, -1.2), (-1.6, -1.2),
                  (-1.6, -1.2))
FEATURE_NAMES = ("1", "phi", "rho", "phi^2", "phi rho", "rho^2", "phi^3", "phi^2 rho",
                 "phi rho^2", "rho^3", "th1", "th2", "th3", "phi th1", "phi th2", "phi th3")
# Fitted by `python scripts/obstacle_relevance.py --fit fit10.npz` to the barrier-free optima
# of `python scripts/obstacle_relevance.py --n 200 --seed 10 --save fit10.npz` (module docstring).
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
                   max_draws: int = MAX_DRAWS) -> tuple[float, float, float]:
    """Draw an obstacle ``(cx, cy, r)`` on the approximate barrier-free optimal path.

    Distribution (module docstring): ``u ~ U(0.4, 0.5)``, ``r ~ U(1/15, 1/10) * reach``,
    centre ``p(u)``, both redrawn until the start gripper and ``target`` are at least
    ``r + reach / 30`` outside the circle.

    Raises:
        ValueError: no draw in ``max_draws`` leaves the start and the target clear.
    """
    reach = sum(params.lengths)
    s = start_gripper(params, x_start)
    t = np.asarray(target, dtype=np.float64)
    d = t - s
    length = math.hypot(d[0], d[1])
    nx, ny = (-d[1] / length, d[0] / length) if length > 0 else (0.0, 0.0)
    c = bulge(params, x_start, target) * length
    margin = CLEARANCE * reach
    for _ in range(max_draws):
        u = rng.uniform(*FRACTION)
        r = rng.uniform(*RADIUS) * reach
        w = 4.0 * u * (1.0 - u) * c
        cx, cy = s[0] + u * d[0] + w * nx, s[1] + u * d[1] + w * ny
        if (math.hypot(s[0] - cx, s[1] - cy) > r + margin
                and math.hypot(t[0] - cx, t[1] - cy) > r + margin):
            return float(cx), float(cy), float(r)
    raise ValueError(f"could not place an obstacle between the start gripper {tuple(s)} and the "
                     f"target {tuple(t)} in {max_draws} draws")
