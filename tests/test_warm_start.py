"""Inverse kinematics (§6.1) and the LQ warm start (§5, (5.1)-(5.12)) of the arm."""

from __future__ import annotations

import numpy as np
import pytest

from arm_env import ArmParams, make_task
from arm_env.baselines.kinematics import (
    ELBOWS,
    inverse_kinematics,
    rod_angle_candidates,
    speed_ik,
)
from arm_env.baselines.warm_start import (
    RECIPES,
    best_warm_start,
    integrator_chain,
    lq_backward,
    lq_solve,
    twist_matrix,
    warm_start,
    warm_starts,
)
from arm_env.dynamics import gripper_position, gripper_velocity, rollout
from arm_env.tasks import TASK_NAMES

PARAMS = ArmParams()
POINTS = [(1.6, 1.2), (0.3, 0.1), (0.0, -2.9), (-1.0, 2.0), (2.5, -0.5), (0.0, 1.0)]


# ------------------------------------------------------------------ inverse kinematics (6.1)
@pytest.mark.parametrize("point", POINTS)
def test_ik_puts_gripper_on_target_for_both_branches(point):
    xs = {e: inverse_kinematics(PARAMS, point, e, reference=[-1.4] * 3) for e in ELBOWS}
    for x in xs.values():
        assert x.shape == (9,)
        np.testing.assert_allclose(gripper_position(PARAMS, x), point, atol=1e-10)
        np.testing.assert_array_equal(x[3:], 0.0)
        rel = np.diff(x[:3])
        assert np.all(np.abs(rel) <= np.pi + 1e-12)  # no joint turned past half a circle
    assert not np.allclose(xs["up"][:2], xs["down"][:2])
    # the thesis's th3: the rod points at the target
    th3 = xs["up"][2]
    assert np.allclose([np.cos(th3), np.sin(th3)], np.asarray(point) / np.hypot(*point))


def test_ik_fallback_when_rod_angle_gives_no_two_link_solution():
    params = ArmParams(lengths=(1.0, 0.5, 1.6))  # |l1 - l2| = 0.5 > 0: a hole for the wrist
    point = (1.6, 0.0)  # th3 = atan2 leaves the wrist at the shoulder
    candidates, fallback = rod_angle_candidates(params, point)
    assert fallback and all(abs(c) > 0.1 for c in candidates)
    xs = [inverse_kinematics(params, point, e) for e in ELBOWS]
    for x in xs:
        np.testing.assert_allclose(gripper_position(params, x), point, atol=1e-10)
    assert not np.allclose(xs[0][:3], xs[1][:3])
    assert not rod_angle_candidates(PARAMS, point)[1]


@pytest.mark.parametrize("point", [(3.1, 0.0), (0.0, -3.5), (0.1, 0.0), (np.nan, 0.0)])
def test_ik_unreachable_raises(point):
    with pytest.raises(ValueError):
        inverse_kinematics(PARAMS, point, "up")


def test_ik_bad_elbow_raises():
    with pytest.raises(ValueError):
        inverse_kinematics(PARAMS, (1.6, 1.2), "sideways")


@pytest.mark.parametrize("elbow", ELBOWS)
def test_speed_ik_gives_requested_gripper_velocity(elbow):
    v = (-1.0, 1.0)
    x = speed_ik(PARAMS, inverse_kinematics(PARAMS, (1.6, 1.2), elbow), v)
    assert x[3] == 0.0  # dth1 fixed (§6.1)
    np.testing.assert_allclose(gripper_velocity(PARAMS, x), v, atol=1e-10)
    np.testing.assert_array_equal(x[6:], 0.0)


def test_speed_ik_singular_falls_back_to_least_squares():
    x = speed_ik(PARAMS, [0.1, 0.5, 0.5], (-1.0, 1.0))  # forearm and rod aligned
    assert np.all(np.isfinite(x)) and x[3] != 0.0
    np.testing.assert_allclose(gripper_velocity(PARAMS, x), (-1.0, 1.0), atol=1e-10)


# ------------------------------------------------------------------ LQ (5.3) vs least squares
def _direct_lq(A, B, Q, w1, w2, P, x1, xf, n):
    """Minimize (5.3) as one least-squares problem in ``u^1..u^N`` (stacked)."""
    nx, nu = B.shape
    # x^k = Phi_k x1 + Gamma_k u, k = 1..N+1
    Phi = [np.linalg.matrix_power(A, k) for k in range(n + 1)]
    Gam = np.zeros((n + 1, nx, n * nu))
    for k in range(1, n + 1):
        for j in range(k):
            Gam[k, :, j * nu:(j + 1) * nu] = Phi[k - 1 - j] @ B
    rows, rhs = [], []
    Pc = np.linalg.cholesky(P + 1e-300 * np.eye(nx)) if np.all(np.diag(P) > 0) else np.sqrt(P)
    rows.append(Pc.T @ Gam[n])
    rhs.append(Pc.T @ (xf - Phi[n] @ x1))
    Qc = np.zeros_like(Q)
    Qc[:3, :3] = np.linalg.cholesky(Q[:3, :3])
    for k in range(n):
        rows.append(np.sqrt(w1) * Qc.T @ Gam[k])
        rhs.append(-np.sqrt(w1) * Qc.T @ Phi[k] @ x1)
    rows.append(np.sqrt(w2) * np.eye(n * nu))
    rhs.append(np.zeros(n * nu))
    u = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0]
    return u.reshape(n, nu)


@pytest.mark.parametrize("order,mask", [(2, None), (3, None), (3, [1, 1, 1, 0, 0, 0, 0, 0, 0])])
def test_riccati_matches_direct_least_squares(order, mask):
    rng = np.random.default_rng(0)
    n, dt, w1, w2 = 6, 0.1, 0.3, 0.05
    A, B = integrator_chain(dt, order)
    Q = twist_matrix(order)
    P = np.diag(np.ones(3 * order) if mask is None else np.asarray(mask, dtype=float))
    x1, xf = rng.normal(size=3 * order), rng.normal(size=3 * order)
    xs, us = lq_solve(A, B, Q, w1, w2, P, x1, xf, n)
    np.testing.assert_allclose(us, _direct_lq(A, B, Q, w1, w2, P, x1, xf, n), atol=1e-9)
    np.testing.assert_allclose(xs[0], x1)
    np.testing.assert_allclose(xs[1:], xs[:-1] @ A.T + us @ B.T, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
def test_riccati_matches_direct_least_squares_both_paths(compiled, monkeypatch):
    """The compiled closed-loop rollout of :func:`lq_solve` and the numpy one agree."""
    from arm_env.baselines import warm_start as ws

    if compiled and not ws.HAVE_NUMBA:
        pytest.skip("numba not installed")
    monkeypatch.setattr(ws, "HAVE_NUMBA", compiled)
    rng = np.random.default_rng(1)
    A, B = integrator_chain(0.1, 3)
    Q = twist_matrix(3)
    x1, xf = rng.normal(size=9), rng.normal(size=9)
    xs, us = ws.lq_solve(A, B, Q, 0.3, 0.05, np.eye(9), x1, xf, 7)
    np.testing.assert_allclose(us, _direct_lq(A, B, Q, 0.3, 0.05, np.eye(9), x1, xf, 7),
                               atol=1e-9)
    np.testing.assert_allclose(xs[1:], xs[:-1] @ A.T + us @ B.T, atol=1e-12)


def test_printed_5_10_lacks_1_over_w2():
    """Erratum: ``dhat`` as printed in (5.10) (no ``1/w2hat`` in its bracket) is not optimal."""
    n, dt, w1, w2 = 6, 0.1, 0.3, 0.05
    A, B = integrator_chain(dt)
    Q = twist_matrix()
    xf = np.ones(6)
    _, offsets = lq_backward(A, B, Q, w1, w2, np.eye(6), xf, n)
    # the printed recursion for the offset at the last step (S_{N+1} = I, v^{N+1} = -xf)
    S, v = np.eye(6), -xf
    SKinv = S @ np.linalg.inv(np.eye(6) + B @ B.T @ S / w2)
    printed = -B.T @ (np.eye(6) - SKinv @ B @ B.T) @ v / w2
    fixed = -B.T @ (np.eye(6) - SKinv @ B @ B.T / w2) @ v / w2
    np.testing.assert_allclose(offsets[-1], fixed, atol=1e-12)
    assert not np.allclose(printed, fixed)


# ------------------------------------------------------------------ warm start (5.5)
def test_tuned_warm_start_replays_onto_lq_trajectory():
    """Small effort weight: the controls, replayed through (3.4), end near ``x_final``."""
    task = make_task("reach_state", PARAMS)
    u = warm_starts(task, PARAMS, "tuned")["warm"]
    assert u.shape == (PARAMS.n_steps, 3) and np.all(np.isfinite(u))
    X = rollout(PARAMS, np.asarray(task.x_start), u)
    np.testing.assert_allclose(X[-1, :6], np.asarray(task.target_state)[:6], atol=0.05)
    assert np.abs(X[-1, 6:]).max() < 0.1  # tau_final = 0
    assert task.distance(PARAMS, X[-1]) < 0.02


def test_tuned_warm_start_reaches_ik_posture():
    task = make_task("reach_point", PARAMS)
    for u in warm_starts(task, PARAMS, "tuned").values():
        X = rollout(PARAMS, np.asarray(task.x_start), u)
        assert task.distance(PARAMS, X[-1]) < 0.02


def test_thesis_warm_start_barely_moves_lq_arm():
    """Measured fact (docs/decisions.md, E7): with ``w1hat = w2hat = 1e-2`` the LQ arm hardly
    moves."""
    task = make_task("reach_state", PARAMS, preset="thesis")
    A, B = integrator_chain(PARAMS.dt)
    xs, _ = lq_solve(A, B, twist_matrix(), 1e-2, 1e-2, np.eye(6), np.asarray(task.x_start)[:6],
                     np.asarray(task.target_state)[:6], PARAMS.n_steps)
    moved = np.abs(xs[-1, :3] - xs[0, :3]).max()
    wanted = np.abs(np.asarray(task.target_state)[:3] - xs[0, :3]).max()
    assert moved < 0.1 * wanted
    u = warm_start(PARAMS, task.x_start, task.target_state, "thesis")
    assert u.shape == (PARAMS.n_steps, 3) and np.all(np.isfinite(u))


@pytest.mark.parametrize("name", TASK_NAMES)
@pytest.mark.parametrize("recipe", sorted(RECIPES))
def test_warm_starts_keys_and_shapes(name, recipe):
    task = make_task(name, PARAMS)
    starts = warm_starts(task, PARAMS, recipe)
    expected = {"warm"} if name == "reach_state" else {"warm_up", "warm_down"}
    assert set(starts) == expected
    for u in starts.values():
        assert u.shape == (PARAMS.n_steps, 3) and np.all(np.isfinite(u))
    key, u = best_warm_start(task, PARAMS, recipe)
    assert key in starts and np.array_equal(u, starts[key])


def test_unknown_recipe_and_missing_task_raise():
    task = make_task("reach_state", PARAMS)
    with pytest.raises(ValueError):
        warm_starts(task, PARAMS, "magic")
    with pytest.raises(ValueError):
        warm_start(PARAMS, task.x_start, task.target_state, "tuned")
