"""Tests of the arm model (2.4) and its Euler step (3.4) against independent derivations.

* ``M`` and ``L`` against a symbolic Euler-Lagrange derivation (sympy) built from the energies
  of docs/model.md#energies (König's theorem), for both inertia conventions and for random arm
  parameters;
* energy conservation in free fall and the power balance ``dE/dt = dtheta . tau``;
* the exact step Jacobians against central differences;
* batched == looped, numba kernels == numpy path, gripper velocity == d/dt gripper position;
* :class:`ArmParams` validation.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from arm_env import dynamics
from arm_env._jit import HAVE_NUMBA
from arm_env.params import INERTIA_CONVENTIONS, ArmParams

CONVENTIONS = ("physical", "thesis")
OMEGA_FACTOR = {"physical": 1, "thesis": 2}  # w_i = factor * dtheta_i (docs/model.md)


def random_states(rng: np.random.Generator, n: int, scale_w: float = 3.0,
                  scale_tau: float = 10.0) -> np.ndarray:
    th = rng.uniform(-np.pi, np.pi, (n, 3))
    w = rng.normal(0.0, scale_w, (n, 3))
    tau = rng.normal(0.0, scale_tau, (n, 3))
    return np.concatenate([th, w, tau], axis=-1)


def random_params(rng: np.random.Generator, inertia: str) -> ArmParams:
    return ArmParams(lengths=tuple(rng.uniform(0.3, 2.0, 3)),
                     masses=tuple(rng.uniform(0.3, 2.0, 3)),
                     g=float(rng.uniform(1.0, 15.0)), inertia=inertia)


# --------------------------------------------------------------------------- symbolic model
def _derive(omega_factor: int):
    """``M(theta)``, ``L(theta, dtheta)`` and ``K + P`` from the Lagrangian, lambdified.

    Arguments of the lambdified functions: ``(th0, th1, th2, w0, w1, w2, l0, l1, l2, m0, m1,
    m2, g)``.
    """
    th = sp.symbols("th0:3", real=True)
    w = sp.symbols("w0:3", real=True)
    l = sp.symbols("l0:3", positive=True)
    m = sp.symbols("m0:3", positive=True)
    g = sp.Symbol("g", positive=True)
    t = sp.Symbol("t")
    # time-dependent angles to differentiate positions
    q = [sp.Function(f"q{i}")(t) for i in range(3)]
    K = 0
    P = 0
    for i in range(3):
        cx = sum(l[j] * sp.cos(q[j]) for j in range(i)) + l[i] / 2 * sp.cos(q[i])
        cy = sum(l[j] * sp.sin(q[j]) for j in range(i)) + l[i] / 2 * sp.sin(q[i])
        vx, vy = sp.diff(cx, t), sp.diff(cy, t)
        inertia = m[i] * l[i] ** 2 / 12
        omega = omega_factor * sp.diff(q[i], t)
        K += m[i] * (vx**2 + vy**2) / 2 + inertia * omega**2 / 2
        P += m[i] * g * cy
    # replace q(t), q'(t) by plain symbols
    subs = {sp.diff(q[i], t): w[i] for i in range(3)}
    K = K.subs(subs)
    subs = {q[i]: th[i] for i in range(3)}
    K = K.subs(subs)
    P = P.subs(subs)
    Lag = K - P
    # Euler-Lagrange: d/dt dLag/dw_i - dLag/dth_i = tau_i
    #   = sum_j (d2Lag/dw_i dw_j) ddth_j + sum_j (d2Lag/dw_i dth_j) w_j - dLag/dth_i
    Msym = sp.Matrix(3, 3, lambda i, j: sp.diff(Lag, w[i], w[j]))
    Lsym = sp.Matrix([
        sum(sp.diff(Lag, w[i], th[j]) * w[j] for j in range(3)) - sp.diff(Lag, th[i])
        for i in range(3)
    ])
    # M must not depend on the velocities (K is quadratic in w)
    assert all(sp.diff(Msym[i, j], wk) == 0 for i in range(3) for j in range(3) for wk in w)
    args = (*th, *w, *l, *m, g)
    return (sp.lambdify(args, Msym, "numpy"), sp.lambdify(args, Lsym, "numpy"),
            sp.lambdify(args, K + P, "numpy"))


@pytest.fixture(scope="module")
def symbolic():
    return {name: _derive(OMEGA_FACTOR[name]) for name in CONVENTIONS}


def _sym_args(params: ArmParams, x: np.ndarray):
    return (*x[:6], *params.lengths, *params.masses, params.g)


@pytest.mark.parametrize("inertia", CONVENTIONS)
@pytest.mark.parametrize("random_arm", [False, True])
def test_mass_matrix_and_bias_match_symbolic_lagrangian(symbolic, inertia, random_arm):
    rng = np.random.default_rng(1 + 2 * random_arm + (inertia == "thesis"))
    params = random_params(rng, inertia) if random_arm else ArmParams(inertia=inertia)
    M_fn, L_fn, E_fn = symbolic[inertia]
    X = random_states(rng, 25)
    M = dynamics.mass_matrix(params, X[:, :3])
    L = dynamics.bias_forces(params, X[:, :3], X[:, 3:6])
    acc = dynamics.angular_acceleration(params, X)
    E = dynamics.energy(params, X)
    for n, x in enumerate(X):
        args = _sym_args(params, x)
        M_ref = np.asarray(M_fn(*args), dtype=float)
        L_ref = np.asarray(L_fn(*args), dtype=float).ravel()
        np.testing.assert_allclose(M[n], M_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(L[n], L_ref, rtol=0, atol=1e-10 * max(1.0, np.abs(L_ref).max()))
        acc_ref = np.linalg.solve(M_ref, x[6:9] - L_ref)
        np.testing.assert_allclose(acc[n], acc_ref, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(E[n], float(E_fn(*args)), rtol=0, atol=1e-10 * max(1, abs(E[n])))


def test_thesis_convention_adds_exactly_three_rod_inertias():
    """``M_thesis - M_physical = diag(3 m_i l_i^2 / 12)`` (w = 2 dth quadruples I w^2 / 2)."""
    assert INERTIA_CONVENTIONS == {"physical": 1.0, "thesis": 4.0}
    th = np.random.default_rng(0).uniform(-3, 3, (7, 3))
    phys, thes = ArmParams(), ArmParams(inertia="thesis")
    diff = dynamics.mass_matrix(thes, th) - dynamics.mass_matrix(phys, th)
    l, m = np.array(phys.lengths), np.array(phys.masses)
    np.testing.assert_allclose(diff, np.broadcast_to(np.diag(3 * m * l**2 / 12), diff.shape),
                               atol=1e-14)


def test_hand_computed_mass_matrix_straight_arm():
    """Arm straight (all angles equal): M_ij = mu_ij l_i l_j (+ rod inertias on the diagonal)."""
    p = ArmParams()  # l = .7, .7, 1.6; m = .8, .8, 1.2
    M = dynamics.mass_matrix(p, np.zeros(3))
    # mu_00 = m0/4 + m1 + m2 = 2.2 ; mu_11 = m1/4 + m2 = 1.4 ; mu_22 = m2/4 = 0.3
    # mu_01 = m1/2 + m2 = 1.6 ; mu_02 = m2/2 = 0.6 ; mu_12 = m2/2 = 0.6
    expected = np.array([
        [2.2 * 0.49 + 0.8 * 0.49 / 12, 1.6 * 0.49, 0.6 * 0.7 * 1.6],
        [1.6 * 0.49, 1.4 * 0.49 + 0.8 * 0.49 / 12, 0.6 * 0.7 * 1.6],
        [0.6 * 0.7 * 1.6, 0.6 * 0.7 * 1.6, 0.3 * 2.56 + 1.2 * 2.56 / 12],
    ])
    np.testing.assert_allclose(M, expected, atol=1e-14)
    # gravity at rest, horizontal arm: G_i = g l_i sum_k m_k a_ki
    L = dynamics.bias_forces(p, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(L, 9.8 * np.array([0.7 * 2.4, 0.7 * 1.6, 1.6 * 0.6]), atol=1e-13)


@pytest.mark.parametrize("inertia", CONVENTIONS)
def test_mass_matrix_symmetric_positive_definite(inertia):
    rng = np.random.default_rng(5)
    for params in (ArmParams(inertia=inertia), random_params(rng, inertia)):
        th = rng.uniform(-10, 10, (200, 3))
        M = dynamics.mass_matrix(params, th)
        np.testing.assert_array_equal(M, np.swapaxes(M, -1, -2))
        eig = np.linalg.eigvalsh(M)
        assert eig.min() > 1e-6, eig.min()


# --------------------------------------------------------------------------- energy
def _free_fall_rhs(params):
    zero_u = np.zeros(3)

    def rhs(_t, x):
        return dynamics.continuous_dynamics(params, x, zero_u)

    return rhs


FREE_FALL_STARTS = {
    # released horizontally with some spin: a violent swing
    "horizontal": np.array([0.0, 0.3, -0.2, 1.0, -2.0, 3.0, 0, 0, 0]),
    # the default start (Appendix A), hanging almost straight down, at rest
    "default": np.array([-1.4, -1.4, -1.4, 0, 0, 0, 0, 0, 0]),
}


@pytest.mark.parametrize("inertia", CONVENTIONS)
@pytest.mark.parametrize("start", sorted(FREE_FALL_STARTS))
def test_energy_conserved_in_free_fall(inertia, start):
    params = ArmParams(inertia=inertia)
    x0 = FREE_FALL_STARTS[start]
    sol = solve_ivp(_free_fall_rhs(params), (0.0, 1.0), x0, method="DOP853", rtol=1e-11,
                    atol=1e-12, dense_output=False, t_eval=np.linspace(0, 1, 101))
    assert sol.success
    E = dynamics.energy(params, sol.y.T)
    # scale: total |kinetic| + |potential| magnitudes, so a near-zero E0 does not blow up
    scale = abs(E[0]) + np.abs(params.constants[9:12]).sum()
    drift = np.abs(E - E[0]).max() / scale
    assert drift < 1e-6, drift
    # the motion is not trivial: the arm does move (otherwise conservation is vacuous)
    assert np.abs(sol.y[:3, -1] - x0[:3]).max() > 0.05


def test_power_balance_with_torques():
    """``dE/dt = dtheta . tau``: tau is the generalized force conjugate to the absolute angles."""
    rng = np.random.default_rng(11)
    for inertia in CONVENTIONS:
        params = random_params(rng, inertia)
        for x in random_states(rng, 10):
            f = dynamics.continuous_dynamics(params, x, np.zeros(3))
            h = 1e-6
            dE = (dynamics.energy(params, x + h * f) - dynamics.energy(params, x - h * f)) / (2 * h)
            np.testing.assert_allclose(dE, x[3:6] @ x[6:9], rtol=1e-6, atol=1e-6)


# Measured drift of the explicit Euler step (3.4) at dt = 1e-3 in 1 s of free fall, as
# max_t |E(t) - E(0)| / (|E(0)| + sum_i G_i) (G_i = g l_i sum_k m_k a_ki, ~36.8 J), default arm:
#   "horizontal" start (E0 = 4.91 J): 2.05e-2 physical (0.85 J; E grows by 17% of E0, Euler is
#       not symplectic), 4.7e-3 thesis;
#   "default" start (at rest at theta = -1.4, E0 = -36.3 J): 4.95e-5 physical, 4.5e-5 thesis.
# At dt = 5e-4 the drift halves (first order). Bounds below are ~2x the measured values.
EULER_DRIFT_BOUND = {"horizontal": 4e-2, "default": 1e-4}


@pytest.mark.parametrize("start", sorted(FREE_FALL_STARTS))
def test_explicit_euler_energy_drift(start):
    params = ArmParams()
    x0 = FREE_FALL_STARTS[start]
    states = dynamics.rollout(params, x0, np.zeros((params.n_steps, 3)))
    E = dynamics.energy(params, states)
    scale = abs(E[0]) + np.abs(params.constants[9:12]).sum()
    drift = np.abs(E - E[0]).max() / scale
    print(f"explicit Euler dt=1e-3, 1 s free fall from {start!r}: "
          f"relative energy drift {drift:.3g}")
    assert drift < EULER_DRIFT_BOUND[start]
    # Euler's drift is first order: halving dt roughly halves it
    p2 = params.replace(dt=5e-4)
    E2 = dynamics.energy(p2, dynamics.rollout(p2, x0, np.zeros((p2.n_steps, 3))))
    drift2 = np.abs(E2 - E2[0]).max() / scale
    assert 0.35 < drift2 / drift < 0.65, (drift, drift2)


# --------------------------------------------------------------------------- Jacobians
@pytest.mark.parametrize("inertia", CONVENTIONS)
def test_step_jacobians_match_central_differences(inertia):
    rng = np.random.default_rng(3)
    params = random_params(rng, inertia).replace(dt=0.01, horizon=1.0)
    X = random_states(rng, 20)
    U = rng.normal(0, 20, (20, 3))
    fx, fu = dynamics.step_jacobians(params, X)
    assert fx.shape == (20, 9, 9) and fu.shape == (20, 9, 3)
    h = 1e-6
    for n in range(len(X)):
        x, u = X[n], U[n]
        num_x = np.empty((9, 9))
        for j in range(9):
            e = np.zeros(9)
            e[j] = h
            num_x[:, j] = (dynamics.step(params, x + e, u)
                           - dynamics.step(params, x - e, u)) / (2 * h)
        num_u = np.empty((9, 3))
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            num_u[:, j] = (dynamics.step(params, x, u + e)
                           - dynamics.step(params, x, u - e)) / (2 * h)
        np.testing.assert_allclose(fx[n], num_x, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(fu[n], num_u, rtol=1e-6, atol=1e-9)


def test_acceleration_jacobian_block_is_not_trivial():
    """The dynamic block of ``f_x`` really carries the ``M^-1`` and the angle terms."""
    params = ArmParams()
    x = np.array([0.3, -0.4, 1.0, 1.0, -2.0, 0.5, 1.0, 2.0, -1.0])
    fx, _ = dynamics.step_jacobians(params, x)
    Minv = np.linalg.inv(dynamics.mass_matrix(params, x[:3]))
    np.testing.assert_allclose(fx[3:6, 6:9], params.dt * Minv, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(fx[:3, 3:6], params.dt * np.eye(3), atol=0)
    np.testing.assert_allclose(fx[6:9], np.eye(9)[6:9], atol=0)
    assert np.abs(fx[3:6, :3]).min() > 0


# --------------------------------------------------------------------------- batching
def test_batched_equals_looped():
    rng = np.random.default_rng(7)
    params = ArmParams(inertia="thesis")
    X = random_states(rng, 12).reshape(3, 4, 9)
    U = rng.normal(0, 10, (3, 4, 3))
    step_b = dynamics.step(params, X, U)
    acc_b = dynamics.angular_acceleration(params, X)
    fx_b, fu_b = dynamics.step_jacobians(params, X)
    pos_b = dynamics.gripper_position(params, X)
    vel_b = dynamics.gripper_velocity(params, X)
    joints_b = dynamics.joint_positions(params, X)
    E_b = dynamics.energy(params, X)
    for i in range(3):
        for j in range(4):
            x, u = X[i, j], U[i, j]
            np.testing.assert_allclose(step_b[i, j], dynamics.step(params, x, u), rtol=0,
                                       atol=1e-13)
            np.testing.assert_allclose(acc_b[i, j], dynamics.angular_acceleration(params, x),
                                       rtol=0, atol=1e-12)
            fx, fu = dynamics.step_jacobians(params, x)
            np.testing.assert_allclose(fx_b[i, j], fx, rtol=0, atol=1e-13)
            np.testing.assert_array_equal(fu_b[i, j], fu)
            np.testing.assert_allclose(pos_b[i, j], dynamics.gripper_position(params, x),
                                       atol=1e-15)
            np.testing.assert_allclose(vel_b[i, j], dynamics.gripper_velocity(params, x),
                                       atol=1e-14)
            np.testing.assert_allclose(joints_b[i, j], dynamics.joint_positions(params, x),
                                       atol=1e-15)
            np.testing.assert_allclose(E_b[i, j], dynamics.energy(params, x), atol=1e-12)
    # one state broadcast against several controls
    x = X[0, 0]
    np.testing.assert_allclose(dynamics.step(params, x, U[0]),
                               np.stack([dynamics.step(params, x, u) for u in U[0]]), atol=1e-13)
    # the gripper is the last joint
    np.testing.assert_allclose(joints_b[..., -1, :], pos_b, atol=1e-14)
    np.testing.assert_array_equal(joints_b[..., 0, :], 0.0)


def test_rollout_batched_equals_looped_and_manual_steps():
    rng = np.random.default_rng(8)
    params = ArmParams(dt=0.01, horizon=0.2)
    N = params.n_steps
    X0 = random_states(rng, 3, scale_w=1.0)
    U = rng.normal(0, 5, (3, N, 3))
    S = dynamics.rollout(params, X0, U)
    assert S.shape == (3, N + 1, 9)
    for b in range(3):
        np.testing.assert_allclose(S[b], dynamics.rollout(params, X0[b], U[b]), atol=1e-13)
        x = X0[b]
        np.testing.assert_array_equal(S[b, 0], x)
        for k in range(N):
            # (3.4) written out: x + dt (A(x) + B u)
            x = x + params.dt * dynamics.continuous_dynamics(params, x, U[b, k])
            np.testing.assert_allclose(S[b, k + 1], x, rtol=1e-12, atol=1e-12)
    # a single start with a batch of control sequences broadcasts
    S2 = dynamics.rollout(params, X0[0], U)
    np.testing.assert_allclose(S2[1], dynamics.rollout(params, X0[0], U[1]), atol=1e-13)


def test_shape_errors():
    params = ArmParams()
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 9\)"):
        dynamics.step(params, np.zeros(8), np.zeros(3))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        dynamics.step(params, np.zeros(9), np.zeros(2))
    with pytest.raises(ValueError, match="controls"):
        dynamics.rollout(params, np.zeros(9), np.zeros(3))


# --------------------------------------------------------------------------- numba kernels
@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (or ARM_ROD_NUMBA=0)")
def test_numba_kernels_equal_numpy_path():
    rng = np.random.default_rng(9)
    params = ArmParams(inertia="thesis")
    k, dt = params.constants, params.dt
    for x in random_states(rng, 20):
        u = rng.normal(0, 10, 3)
        out = np.empty(9)
        dynamics._step_nb(x, u, k, dt, out)
        np.testing.assert_allclose(out, dynamics.step(params, x, u), rtol=0, atol=1e-12)
        jac = np.empty((3, 9))
        acc = dynamics._accel_jacobian_nb(x, k, jac)
        fx, _ = dynamics.step_jacobians(params, x)
        np.testing.assert_allclose(jac, (fx[3:6] - np.eye(9)[3:6]) / dt, rtol=0, atol=1e-9)
        ref = np.empty((3, 9))
        dynamics._accel_jacobian_kernel(x, k, ref)
        np.testing.assert_allclose(jac, ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.array(acc), dynamics.angular_acceleration(params, x),
                                   rtol=0, atol=1e-12)
        acc2 = dynamics._accel_nb(x, k)
        np.testing.assert_allclose(np.array(acc2[:3]), dynamics.angular_acceleration(params, x),
                                   rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- gripper
def test_gripper_velocity_is_time_derivative_of_position():
    params = ArmParams()
    x0 = np.array([-0.5, 0.4, 1.2, 2.0, -1.0, 3.0, 5.0, -3.0, 1.0])
    u = np.array([10.0, -20.0, 5.0])
    sol = solve_ivp(lambda _t, x: dynamics.continuous_dynamics(params, x, u), (0.0, 0.5), x0,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    h = 1e-5
    for t in np.linspace(0.05, 0.45, 9):
        num = (dynamics.gripper_position(params, sol.sol(t + h))
               - dynamics.gripper_position(params, sol.sol(t - h))) / (2 * h)
        np.testing.assert_allclose(dynamics.gripper_velocity(params, sol.sol(t)), num,
                                   rtol=1e-6, atol=1e-6)


def test_gripper_position_hand_values():
    params = ArmParams()
    np.testing.assert_allclose(dynamics.gripper_position(params, np.zeros(9)), [3.0, 0.0],
                               atol=1e-15)
    x = np.zeros(9)
    x[:3] = [np.pi / 2, 0.0, -np.pi / 2]
    np.testing.assert_allclose(dynamics.gripper_position(params, x), [0.7, 0.7 - 1.6],
                               atol=1e-14)
    np.testing.assert_allclose(dynamics.joint_positions(params, x),
                               [[0, 0], [0, 0.7], [0.7, 0.7], [0.7, -0.9]], atol=1e-14)
    x[3:6] = [1.0, 2.0, 3.0]
    # v = sum l_k w_k (-sin th_k, cos th_k) = .7*1*(-1, 0) + .7*2*(0, 1) + 1.6*3*(1, 0)
    np.testing.assert_allclose(dynamics.gripper_velocity(params, x), [-0.7 + 4.8, 1.4],
                               atol=1e-14)


# --------------------------------------------------------------------------- parameters
def test_params_defaults():
    p = ArmParams()
    assert p.lengths == (0.7, 0.7, 1.6) and p.masses == (0.8, 0.8, 1.2)
    assert p.g == 9.8 and p.dt == 1e-3 and p.horizon == 1.0 and p.inertia == "physical"
    assert p.n_steps == 1000
    assert p.reach == pytest.approx(3.0)
    assert ArmParams(dt=0.01, horizon=0.3).n_steps == 30


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"inertia": "spinning"}, r"unknown inertia convention 'spinning'.*physical.*thesis"),
        ({"lengths": (0.7, -0.7, 1.6)}, r"lengths must be finite and positive"),
        ({"lengths": (0.7, 0.0, 1.6)}, r"lengths must be finite and positive"),
        ({"masses": (0.8, float("nan"), 1.2)}, r"masses must be finite and positive"),
        ({"lengths": (0.7, 0.7)}, r"3 values each"),
        ({"g": -9.8}, r"g must be finite"),
        ({"dt": 0.0}, r"dt must be finite and positive"),
        ({"horizon": -1.0}, r"horizon must be finite and positive"),
        ({"dt": 0.3, "horizon": 1.0}, r"horizon / dt must be a positive integer"),
        ({"dt": 2.0, "horizon": 1.0}, r"horizon / dt must be a positive integer"),
    ],
)
def test_params_validation(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ArmParams(**kwargs)
