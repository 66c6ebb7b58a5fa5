"""Tests of ``acceleration_hessian`` / ``_accel_hessian_kernel``: ``sum_r p_r d^2 a_r / dx dx``.

* against central differences of the exact Jacobian ``acceleration_jacobians`` (contracted
  with ``p``) and, more coarsely, second differences of ``p . angular_acceleration``, for both
  inertia conventions and random arm parameters;
* symmetry and the zero blocks (tau-tau, dtheta-tau, off-diagonal dtheta-dtheta);
* batched == looped, broadcasting of ``x`` against ``p``, numba kernel == numpy path;
* shape validation.
"""

from __future__ import annotations

import numpy as np
import pytest

from arm_env import dynamics
from arm_env._jit import HAVE_NUMBA
from arm_env.params import ArmParams

CONVENTIONS = ("physical", "thesis")


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    th = rng.uniform(-np.pi, np.pi, (n, 3))
    w = rng.normal(0.0, 3.0, (n, 3))
    tau = rng.normal(0.0, 20.0, (n, 3))
    return np.concatenate([th, w, tau], axis=-1)


def random_params(rng: np.random.Generator, inertia: str) -> ArmParams:
    return ArmParams(lengths=tuple(rng.uniform(0.3, 2.0, 3)),
                     masses=tuple(rng.uniform(0.3, 2.0, 3)),
                     g=float(rng.uniform(1.0, 15.0)), inertia=inertia)


def fd_hessian(params: ArmParams, x: np.ndarray, p: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """Central differences of ``p . d a / dx`` (exact Jacobian): ``(N, 9, 9)``, row = d/dx_i."""
    rows = []
    for i in range(9):
        e = np.zeros(9)
        e[i] = h
        gp = np.einsum("nr,nrj->nj", p, dynamics.acceleration_jacobians(params, x + e))
        gm = np.einsum("nr,nrj->nj", p, dynamics.acceleration_jacobians(params, x - e))
        rows.append((gp - gm) / (2 * h))
    return np.stack(rows, axis=-2)


def assert_close_scaled(H: np.ndarray, ref: np.ndarray, rtol: float) -> None:
    """Entry-wise ``|H - ref| <= rtol (|ref| + max|ref|)`` per state."""
    scale = np.abs(ref).max(axis=(-2, -1), keepdims=True)
    err = np.abs(H - ref)
    bad = err > rtol * (np.abs(ref) + scale)
    assert not bad.any(), f"max scaled error {(err / (np.abs(ref) + scale)).max():.3e}"


@pytest.mark.parametrize("inertia", CONVENTIONS)
def test_matches_finite_differences_of_jacobian(inertia):
    rng = np.random.default_rng(1)
    for params in (ArmParams(inertia=inertia), random_params(rng, inertia)):
        x = random_states(rng, 40)
        p = rng.normal(0.0, 1.0, (40, 3))
        H = dynamics.acceleration_hessian(params, x, p)
        assert H.shape == (40, 9, 9)
        assert_close_scaled(H, fd_hessian(params, x, p), 1e-6)


@pytest.mark.parametrize("inertia", CONVENTIONS)
def test_matches_second_differences_of_acceleration(inertia):
    """Independent of the Jacobian kernel: 4-point second differences of ``p . a``."""
    rng = np.random.default_rng(2)
    params = ArmParams(inertia=inertia)
    x = random_states(rng, 10)
    p = rng.normal(0.0, 1.0, (10, 3))
    h = 1e-4

    def phi(xs):
        return (p * dynamics.angular_acceleration(params, xs)).sum(-1)

    ref = np.empty((10, 9, 9))
    eye = h * np.eye(9)
    for i in range(9):
        for j in range(9):
            ref[:, i, j] = (phi(x + eye[i] + eye[j]) - phi(x + eye[i] - eye[j])
                            - phi(x - eye[i] + eye[j]) + phi(x - eye[i] - eye[j])) / (4 * h * h)
    assert_close_scaled(dynamics.acceleration_hessian(params, x, p), ref, 1e-4)


@pytest.mark.parametrize("inertia", CONVENTIONS)
def test_symmetric_and_zero_blocks(inertia):
    rng = np.random.default_rng(3)
    params = ArmParams(inertia=inertia)
    x = random_states(rng, 50)
    H = dynamics.acceleration_hessian(params, x, rng.normal(0.0, 1.0, (50, 3)))
    np.testing.assert_array_equal(H, np.swapaxes(H, -1, -2))
    assert np.all(H[:, 6:, 6:] == 0.0)   # tau-tau
    assert np.all(H[:, 3:6, 6:] == 0.0)  # dtheta-tau
    ww = H[:, 3:6, 3:6]
    assert np.all(ww[:, ~np.eye(3, dtype=bool)] == 0.0)  # dtheta-dtheta off the diagonal
    # the nonzero blocks really are nonzero
    assert np.all(np.abs(H[:, :3, 6:]).max(axis=(-2, -1)) > 0)
    assert np.all(np.abs(H[:, :3, 3:6]).max(axis=(-2, -1)) > 0)
    assert np.all(np.abs(np.diagonal(ww, axis1=-2, axis2=-1)).max(-1) > 0)


def test_linear_in_p():
    rng = np.random.default_rng(4)
    params = ArmParams()
    x = random_states(rng, 8)
    p = rng.normal(0.0, 1.0, (8, 3))
    H = dynamics.acceleration_hessian(params, x, p)
    parts = sum(p[:, r, None, None] * dynamics.acceleration_hessian(params, x, np.eye(3)[r])
                for r in range(3))
    np.testing.assert_allclose(H, parts, rtol=1e-12, atol=1e-10)


def test_batched_equals_looped_and_broadcasts():
    rng = np.random.default_rng(5)
    params = ArmParams(inertia="thesis")
    x = random_states(rng, 12)
    p = rng.normal(0.0, 1.0, (12, 3))
    H = dynamics.acceleration_hessian(params, x, p)
    looped = np.stack([dynamics.acceleration_hessian(params, x[n], p[n]) for n in range(12)])
    assert looped.shape == (12, 9, 9)
    np.testing.assert_allclose(H, looped, rtol=1e-13, atol=1e-12)
    # (B, T, 9) batch
    H3 = dynamics.acceleration_hessian(params, x.reshape(3, 4, 9), p.reshape(3, 4, 3))
    np.testing.assert_allclose(H3.reshape(12, 9, 9), H, rtol=1e-13, atol=1e-12)
    # one p for all states, and one state for many p
    Hp = dynamics.acceleration_hessian(params, x, p[0])
    np.testing.assert_allclose(Hp[3], dynamics.acceleration_hessian(params, x[3], p[0]),
                               rtol=1e-13, atol=1e-12)
    Hx = dynamics.acceleration_hessian(params, x[0], p)
    assert Hx.shape == (12, 9, 9)
    np.testing.assert_allclose(Hx[5], dynamics.acceleration_hessian(params, x[0], p[5]),
                               rtol=1e-13, atol=1e-12)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("inertia", CONVENTIONS)
def test_numba_kernel_matches_numpy(inertia):
    rng = np.random.default_rng(6)
    params = ArmParams(inertia=inertia)
    k = params.constants
    x = random_states(rng, 20)
    p = rng.normal(0.0, 1.0, (20, 3))
    H = dynamics.acceleration_hessian(params, x, p)
    jac = np.empty((3, 9))
    for n in range(20):
        out = np.full((9, 9), np.nan)  # every entry must be written
        dynamics._accel_jacobian_nb(x[n], k, jac)
        res = dynamics._accel_hessian_nb(x[n], p[n], k, jac, out)
        assert res is out or np.shares_memory(res, out)
        scale = np.abs(H[n]).max()
        np.testing.assert_allclose(out, H[n], rtol=1e-12, atol=1e-12 * scale)


def test_writes_every_entry_numpy():
    rng = np.random.default_rng(7)
    params = ArmParams()
    x = random_states(rng, 4)
    p = rng.normal(0.0, 1.0, (4, 3))
    jac = np.empty((4, 3, 9))
    dynamics._accel_jacobian_kernel(x, params.constants, jac)
    out = np.full((4, 9, 9), np.nan)
    dynamics._accel_hessian_kernel(x, p, params.constants, jac, out)
    assert np.isfinite(out).all()
    np.testing.assert_array_equal(out, dynamics.acceleration_hessian(params, x, p))


@pytest.mark.parametrize("x_shape, p_shape", [((8,), (3,)), ((9,), (2,)), ((4, 10), (4, 3)),
                                               ((4, 9), (4, 4)), ((4, 9), (5, 3))])
def test_bad_shapes_raise(x_shape, p_shape):
    with pytest.raises(ValueError):
        dynamics.acceleration_hessian(ArmParams(), np.zeros(x_shape), np.zeros(p_shape))
