r"""Inverse kinematics of the arm for the warm start of the §6 tasks (thesis §6.1).

The terminal term of a point task, ``q_final(x) = |e^3(x) - e_final|^2`` (6.1), is minimized
by every posture whose gripper ``e^3`` (2.1) is on the target. The thesis picks one analytically:

1. the rod points at the target, ``tan th3 = e_2 / e_1``. Of the two angles with this tangent
   we take ``th3 = atan2(e_2, e_1)``, the one pointing *towards* the target (the thesis writes
   ``tan th3 = 0`` when ``e_1 = 0``, i.e. ``th3 = 0``; ``atan2`` gives the right ``+-pi/2``);
2. the wrist ``w = e_final - l3 (cos th3, sin th3)`` is then reached by the two-link arm
   ``l1 (cos th1, sin th1) + l2 (cos th2, sin th2) = w``, which has two solutions, elbow
   ``"up"`` and ``"down"``;
3. for a target speed (Fig. 7) fix ``dth1 = 0`` and solve the 2x2 system
   ``-l2 sin th2 dth2 - l3 sin th3 dth3 = v_1``, ``l2 cos th2 dth2 + l3 cos th3 dth3 = v_2``.

**Fallback (not in the thesis).** With ``th3 = atan2`` the wrist distance is
``|w| = | |e| - l3 |``, the smallest over all ``th3``. The two-link problem needs
``|l1 - l2| <= |w| <= l1 + l2``; with the default lengths (``l1 = l2``) it always holds, but
with ``l1 != l2`` a target at ``|e| ~ l3`` leaves the wrist too close to the shoulder. Then
``th3`` is turned away from ``atan2`` by the smallest angle ``delta`` that makes the problem
solvable with a margin: ``|w|^2 = |e|^2 + l3^2 - 2 l3 |e| cos(delta) = r_w^2``,
``r_w = |l1 - l2| + FALLBACK_MARGIN (l1 + l2 - |l1 - l2|)`` (closed form, so no scan is needed;
the margin keeps the elbow off its fully folded posture, where both branches coincide); of
``+delta`` and ``-delta`` the one with the smaller twist
``th1^2 + (th2 - th1)^2 + (th3 - th2)^2`` (5.4) is kept. A target outside the workspace annulus
raises ``ValueError``.

**Singular speed IK.** When ``sin(th3 - th2) ~ 0`` the forearm and the rod are aligned and the
2x2 system is singular; then ``dth1 = 0`` is given up and the minimum-norm solution of the full
2x3 system ``J dtheta = v`` (least squares when even that is rank deficient) is returned.

Every function returns a full state ``x_final = [theta, dtheta, tau]`` (9) with
``tau_final = 0``.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from arm_env.params import ArmParams
from arm_env.tasks import workspace_radii

Elbow = Literal["up", "down"]
ELBOWS: tuple[Elbow, Elbow] = ("up", "down")
FALLBACK_MARGIN = 0.05  # fallback wrist distance: this fraction of the two-link range past |l1-l2|
SINGULAR_TOL = 1e-6  # |sin(th3 - th2)| below which the 2x2 speed system counts as singular


def _wrap(angle: float) -> float:
    """``angle`` shifted by a multiple of ``2 pi`` into ``(-pi, pi]``."""
    return math.pi - math.fmod(math.pi - angle, 2.0 * math.pi) % (2.0 * math.pi)


def _chain(th1: float, phi: float, psi: float, reference: np.ndarray | None) -> np.ndarray:
    """Absolute angles from ``th1`` and the joint angles ``phi = th2 - th1``, ``psi = th3 - th2``.

    The relative angles are kept in ``(-pi, pi]`` (no joint turns more than half a circle); the
    whole posture is then shifted by the multiple of ``2 pi`` that brings its angles nearest, in
    the mean, to ``reference`` (``None``: to zero).
    """
    theta = th1 + np.array([0.0, _wrap(phi), _wrap(phi) + _wrap(psi)])
    ref = np.zeros(3) if reference is None else np.asarray(reference, dtype=np.float64)[:3]
    shift = 2.0 * np.pi * np.round(np.mean(ref - theta) / (2.0 * np.pi))
    return theta + shift


def _twist(theta: np.ndarray) -> float:
    """``<x, Qhat x> = th1^2 + (th2 - th1)^2 + (th3 - th2)^2`` (5.4)."""
    return float(theta[0] ** 2 + (theta[1] - theta[0]) ** 2 + (theta[2] - theta[1]) ** 2)


def two_link_ik(l1: float, l2: float, wrist: np.ndarray, elbow: Elbow) -> tuple[float, float]:
    """``th1, th2`` with ``l1 (cos th1, sin th1) + l2 (cos th2, sin th2) = wrist``.

    ``elbow="down"`` turns the forearm counter-clockwise from the upper arm
    (``th2 - th1 in [0, pi]``), so the elbow lies clockwise of the shoulder-wrist line (below
    it for a wrist to the right of the shoulder); ``"up"`` is the mirror image. The cosine of the
    elbow angle is clipped to ``[-1, 1]``, so a wrist just outside the reach (rounding) lands
    on the nearest boundary posture.
    """
    if elbow not in ELBOWS:
        raise ValueError(f"elbow must be one of {ELBOWS}, got {elbow!r}")
    wx, wy = float(wrist[0]), float(wrist[1])
    cos_phi = (wx * wx + wy * wy - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    phi = math.acos(min(1.0, max(-1.0, cos_phi)))
    if elbow == "up":
        phi = -phi
    th1 = math.atan2(wy, wx) - math.atan2(l2 * math.sin(phi), l1 + l2 * math.cos(phi))
    return th1, th1 + phi


def rod_angle_candidates(params: ArmParams, point: np.ndarray) -> tuple[list[float], bool]:
    """Rod angles ``th3`` to try for ``point`` and whether the fallback was needed.

    The thesis's ``th3 = atan2(e_2, e_1)`` when the two-link problem is then solvable, else
    ``atan2 +- delta`` with the smallest ``delta`` that makes it solvable (module docstring).
    """
    l1, l2, l3 = params.lengths
    e = np.asarray(point, dtype=np.float64)
    r = math.hypot(e[0], e[1])
    inner, outer = workspace_radii(params)
    tol = 1e-9 * outer
    if not (inner - tol <= r <= outer + tol) or not np.all(np.isfinite(e)):
        raise ValueError(
            f"unreachable point {tuple(e.tolist())}: its distance {r:.4f} m from the shoulder "
            f"must lie in [{inner:.4f}, {outer:.4f}] m (the arm's workspace)")
    base = math.atan2(e[1], e[0])
    r_min, r_max = abs(l1 - l2), l1 + l2
    wrist0 = abs(r - l3)  # |w| at delta = 0, the smallest over all th3
    if r_min - tol <= wrist0 <= r_max + tol:
        return [base], False
    # wrist0 < r_min (wrist0 > r_max would put the point outside the annulus)
    if r < tol:  # target at the shoulder: every th3 gives |w| = l3, so any direction works
        return [base], True
    target = r_min + FALLBACK_MARGIN * (r_max - r_min)
    cos_delta = (r * r + l3 * l3 - target * target) / (2.0 * l3 * r)
    delta = math.acos(min(1.0, max(-1.0, cos_delta)))
    return [base + delta, base - delta], True


def inverse_kinematics(params: ArmParams, point, elbow: Elbow = "up",
                       reference: np.ndarray | None = None) -> np.ndarray:
    """Posture ``x_final`` putting the gripper ``e^3`` on ``point`` (§6.1, minimizer of (6.1)).

    Args:
        params: arm parameters (lengths).
        point: gripper target ``e_final = (e_1, e_2)`` [m].
        elbow: ``"up"`` or ``"down"``, the branch of the two-link problem.
        reference: angles (3) near which the result is expressed (e.g. the start posture):
            the joint angles ``th2 - th1``, ``th3 - th2`` lie in ``(-pi, pi]`` and the posture
            is shifted by the multiple of ``2 pi`` nearest, in the mean, to ``reference``
            (``None``: zero). The thesis asks ``th1, th2 in [-pi, pi]``, which can make a joint
            turn by more than ``pi``.

    Returns:
        ``x_final`` (9): ``[th1, th2, th3, 0, 0, 0, 0, 0, 0]``.

    Raises:
        ValueError: ``point`` outside the workspace annulus, or an unknown ``elbow``.
    """
    if elbow not in ELBOWS:
        raise ValueError(f"elbow must be one of {ELBOWS}, got {elbow!r}")
    l1, l2, l3 = params.lengths
    e = np.asarray(point, dtype=np.float64).reshape(2)
    best = None
    for th3 in rod_angle_candidates(params, e)[0]:
        wrist = e - l3 * np.array([math.cos(th3), math.sin(th3)])
        th1, th2 = two_link_ik(l1, l2, wrist, elbow)
        theta = _chain(th1, th2 - th1, th3 - th2, reference)
        if best is None or _twist(theta) < _twist(best):
            best = theta
    x = np.zeros(9)
    x[:3] = best
    return x


def speed_ik(params: ArmParams, theta, velocity) -> np.ndarray:
    """Angular velocities giving the gripper velocity ``velocity`` at posture ``theta`` (§6.1).

    With ``dth1 = 0`` the gripper velocity ``de^3/dt = sum_k l_k dth_k (-sin th_k, cos th_k)``
    is linear in ``dth2, dth3``; the 2x2 system has determinant ``l2 l3 sin(th3 - th2)``.
    When ``|sin(th3 - th2)| < SINGULAR_TOL`` the minimum-norm (least-squares) solution of the
    full 2x3 system is used instead, which frees ``dth1``.

    Args:
        theta: angles (3), or a state (9) whose first three entries are taken.
        velocity: target gripper velocity ``(v_1, v_2)`` [m/s].

    Returns:
        ``x_final`` (9): ``[theta, 0, dth2, dth3, 0, 0, 0]``.
    """
    l = np.asarray(params.lengths)
    th = np.asarray(theta, dtype=np.float64)[:3]
    v = np.asarray(velocity, dtype=np.float64).reshape(2)
    jac = np.stack([-l * np.sin(th), l * np.cos(th)])  # d e3_dot / d dtheta (2 x 3)
    x = np.zeros(9)
    x[:3] = th
    if abs(math.sin(th[2] - th[1])) >= SINGULAR_TOL:
        x[4:6] = np.linalg.solve(jac[:, 1:], v)
    else:
        x[3:6] = np.linalg.lstsq(jac, v, rcond=None)[0]
    return x


def ik_targets(params: ArmParams, point, velocity=None,
               reference: np.ndarray | None = None) -> dict[Elbow, np.ndarray]:
    """``x_final`` for both elbow branches (with speed IK when ``velocity`` is given)."""
    out: dict[Elbow, np.ndarray] = {}
    for elbow in ELBOWS:
        x = inverse_kinematics(params, point, elbow, reference)
        out[elbow] = x if velocity is None else speed_ik(params, x, velocity)
    return out
