"""Tests of the cost terms: exact gradients / Hessians, symmetry, barrier finiteness, values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from arm_env import costs, tasks
from arm_env._jit import HAVE_NUMBA
from arm_env.dynamics import gripper_position
from arm_env.params import ArmParams

PARAMS = ArmParams()
CENTER, RADIUS = (1.9, -0.6), 0.3
DELTA = tasks.OBSTACLE_DELTA


def random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    th = rng.uniform(-np.pi, np.pi, (n, 3))
    w = rng.normal(0.0, 2.0, (n, 3))
    tau = rng.normal(0.0, 5.0, (n, 3))
    return np.concatenate([th, w, tau], axis=-1)


def states_near_circle(rng: np.random.Generator, n: int, center, radius, offsets) -> np.ndarray:
    """States whose gripper is at distance ``radius + offset`` from ``center``.

    Start from random angles and move the obstacle instead of the arm: returns states and
    per-state centres so that ``|e3 - c| = radius + offset``.
    """
    X = random_states(rng, n)
    e = gripper_position(PARAMS, X)
    ang = rng.uniform(-np.pi, np.pi, n)
    rad = radius + np.asarray(offsets)
    centers = e - rad[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    return X, centers


TERMS = {
    "state": costs.StateError(tuple(np.linspace(-1, 1, 9))),
    "point": costs.GripperPointError((1.6, 1.2)),
    "velocity": costs.GripperVelocityError((-1.0, 1.0)),
    "twist": costs.TwistPenalty(),
    "barrier": costs.ObstacleBarrier(CENTER, RADIUS, DELTA),
    "sum": costs.SumOfTerms((costs.GripperPointError((1.6, 1.2)),
                             costs.GripperVelocityError((-1.0, 1.0)))),
}


def numeric_grad(term, x, h):
    g = np.empty(9)
    for j in range(9):
        e = np.zeros(9)
        e[j] = h
        g[j] = (term.value(PARAMS, x + e) - term.value(PARAMS, x - e)) / (2 * h)
    return g


def numeric_hess(term, x, h):
    H = np.empty((9, 9))
    for j in range(9):
        e = np.zeros(9)
        e[j] = h
        H[:, j] = (term.derivatives(PARAMS, x + e, 1)[1]
                   - term.derivatives(PARAMS, x - e, 1)[1]) / (2 * h)
    return H


def check_derivatives(term, X, h=1e-6, rtol=1e-6):
    v, g, H = term.derivatives(PARAMS, X, 2)
    assert v.shape == X.shape[:-1] and g.shape == X.shape and H.shape == X.shape + (9,)
    np.testing.assert_allclose(v, term.value(PARAMS, X), rtol=1e-13, atol=0)
    np.testing.assert_allclose(term.derivatives(PARAMS, X, 1)[1], g, rtol=1e-13, atol=0)
    # symmetric up to round-off (the chain rule's J' H_e J is not bit-symmetric)
    np.testing.assert_allclose(H, np.swapaxes(H, -1, -2), rtol=1e-13,
                               atol=1e-13 * np.abs(H).max())
    for n in range(len(X)):
        gs = max(1.0, np.abs(g[n]).max())
        hs = max(1.0, np.abs(H[n]).max())
        np.testing.assert_allclose(g[n], numeric_grad(term, X[n], h), rtol=rtol, atol=rtol * gs)
        np.testing.assert_allclose(H[n], numeric_hess(term, X[n], h), rtol=rtol, atol=rtol * hs)
        # per-state call equals the batched one
        v1, g1, H1 = term.derivatives(PARAMS, X[n], 2)
        np.testing.assert_allclose(v1, v[n], rtol=1e-14)
        np.testing.assert_allclose(g1, g[n], rtol=1e-13, atol=1e-13 * gs)
        np.testing.assert_allclose(H1, H[n], rtol=1e-13, atol=1e-13 * hs)


@pytest.mark.parametrize("name", sorted(TERMS))
def test_derivatives_match_central_differences(name):
    rng = np.random.default_rng(sorted(TERMS).index(name))
    check_derivatives(TERMS[name], random_states(rng, 12))


def barrier_profile(s, delta):
    """Reference profile written independently: ``s^-2`` for ``s >= delta``, else its
    second-order Taylor continuation at ``delta``."""
    if s >= delta:
        return s**-2
    ds = s - delta
    return delta**-2 - 2 * delta**-3 * ds + 3 * delta**-4 * ds * ds


# distances from the circle [m]: inside, on it, across the switch s = delta (~ delta / 2r =
# 0.033 m for r = 0.3) and outside
OFFSETS = [-0.2, -0.05, -0.01, 0.0, 0.01, DELTA / (2 * RADIUS), 0.04, 0.1, 0.5]


@pytest.mark.parametrize("offset", OFFSETS)
def test_barrier_derivatives_near_circle(offset):
    """Near the circle the barrier is steep: its derivatives are still exact."""
    rng = np.random.default_rng(int(1e4 * (offset + 1)))
    X, centers = states_near_circle(rng, 6, CENTER, RADIUS, np.full(6, offset))
    for x, c in zip(X, centers, strict=True):
        term = costs.ObstacleBarrier(tuple(c), RADIUS, DELTA)
        check_derivatives(term, x[None], h=1e-7, rtol=2e-5)
        e = gripper_position(PARAMS, x)
        s = float(((e - c) ** 2).sum() - RADIUS**2)
        assert term.value(PARAMS, x) == pytest.approx(barrier_profile(s, DELTA), rel=1e-10)


def test_barrier_profile_is_c2_at_the_switch_and_monotone():
    """Value, slope and curvature agree on both sides of ``s = delta``; q decreases in s."""
    term = costs.ObstacleBarrier((0.0, 0.0), 1.0, DELTA)
    x = np.zeros(9)
    x[:3] = 0.0  # gripper (3, 0); move the centre along x to set s = |e - c|^2 - r^2

    def at(s):
        cx = 3.0 - np.sqrt(1.0 + s)
        return costs.ObstacleBarrier((cx, 0.0), 1.0, DELTA).derivatives(PARAMS, x, 2)

    lo, hi = at(DELTA - 1e-9), at(DELTA + 1e-9)
    for a, b in zip(lo, hi, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-6 * np.abs(b).max())
    s_grid = np.linspace(-0.9, 2.0, 3001)
    vals = np.array([float(at(s)[0]) for s in s_grid])
    assert np.all(np.diff(vals) < 0)
    assert term.delta == tasks.OBSTACLE_DELTA == DELTA


def test_barrier_finite_everywhere():
    rng = np.random.default_rng(0)
    on_circle = 6.0 / DELTA**2  # profile at s = 0
    X, centers = states_near_circle(rng, 50, CENTER, RADIUS, np.zeros(50))
    for x, c in zip(X, centers, strict=True):
        t = costs.ObstacleBarrier(tuple(c), RADIUS, DELTA)
        v, g, H = t.derivatives(PARAMS, x, 2)
        assert np.isfinite(v) and np.all(np.isfinite(g)) and np.all(np.isfinite(H))
        assert v == pytest.approx(on_circle, rel=1e-9)
    # exactly on the circle: arm straight up (gripper (0, 3)), centre (0.25, 3), r = 0.25
    up = np.zeros(9)
    up[:3] = np.pi / 2
    t = costs.ObstacleBarrier((0.25, 3.0), 0.25, DELTA)
    v, g, H = t.derivatives(PARAMS, up, 2)
    assert v == pytest.approx(on_circle, rel=1e-12)
    assert np.all(np.isfinite(g)) and np.all(np.isfinite(H))
    # still pushes outwards on the circle: dq/dth_i = 2 beta'(0) delta . l_i (-1, 0),
    # beta'(0) = -2 / delta^3 - 6 / delta^3 = -8 / delta^3, delta = (-0.25, 0)
    np.testing.assert_allclose(g[:3], 2 * (-8 / DELTA**3) * 0.25 * np.array(PARAMS.lengths),
                               rtol=1e-12)
    x0 = np.zeros(9)  # arm straight along +x, gripper (3, 0)
    # exactly at the centre: s = -r^2, delta = 0: zero gradient, finite Hessian, the maximum
    t = costs.ObstacleBarrier((3.0, 0.0), RADIUS, DELTA)
    v, g, H = t.derivatives(PARAMS, x0, 2)
    assert v == pytest.approx(barrier_profile(-RADIUS**2, DELTA), rel=1e-13)
    assert v > on_circle
    np.testing.assert_array_equal(g, 0.0)
    assert np.all(np.isfinite(H))
    # on many random states, everything is finite and positive
    term = costs.ObstacleBarrier(CENTER, RADIUS, DELTA)
    X = random_states(rng, 2000)
    v, g, H = term.derivatives(PARAMS, X, 2)
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(g)) and np.all(np.isfinite(H))
    assert np.all(v > 0) and np.all(v <= barrier_profile(-RADIUS**2, DELTA) * (1 + 1e-12))
    # far away it is small
    assert costs.ObstacleBarrier((10.0, 10.0), RADIUS, DELTA).value(PARAMS, x0) < 1e-3


def test_barrier_hand_value_and_gradient():
    """Arm straight up (all angles pi/2): gripper (0, 3); obstacle centre (1, 3), r = 0.5."""
    x = np.zeros(9)
    x[:3] = np.pi / 2
    term = costs.ObstacleBarrier((1.0, 3.0), 0.5, DELTA)
    s = 1.0 - 0.25  # > delta: the thesis's form s^-2
    v, g, _ = term.derivatives(PARAMS, x, 2)
    assert v == pytest.approx(1.0 / s**2, rel=1e-13)
    # dq/de = -2 s^-3 (2 delta), delta = e - c = (-1, 0); de/dth_i = l_i (-sin, cos) = (-l_i, 0)
    dq_de = -2 * s**-3 * 2 * np.array([-1.0, 0.0])
    expected = np.zeros(9)
    expected[:3] = dq_de[0] * -np.array(PARAMS.lengths)
    np.testing.assert_allclose(g, expected, rtol=1e-12, atol=1e-12)


def test_hand_values_straight_arm():
    """Arm straight along +x: gripper (3, 0)."""
    x = np.zeros(9)
    # point error, target (1.6, 1.2): 1.4^2 + 1.2^2 = 3.4
    v, g, H = costs.GripperPointError((1.6, 1.2)).derivatives(PARAMS, x, 2)
    assert v == pytest.approx(3.4, rel=1e-14)
    # grad_th_i = 2 (e - t) . l_i (-sin, cos) = 2 * (-1.2) * l_i
    np.testing.assert_allclose(g, [-1.68, -1.68, -3.84, 0, 0, 0, 0, 0, 0], atol=1e-13)
    # H_ij = 2 l_i l_j (-sin_i, cos_i).(-sin_j, cos_j) + diag(2 (e-t) . l_i (-cos_i, -sin_i))
    l = np.array(PARAMS.lengths)
    expected = 2 * np.outer(l, l) + np.diag(2 * 1.4 * -l)
    np.testing.assert_allclose(H[:3, :3], expected, atol=1e-13)
    np.testing.assert_array_equal(H[3:], 0.0)

    # velocity with dtheta = (1, 2, 3): v = (0, 0.7 + 1.4 + 4.8) = (0, 6.9)
    x[3:6] = [1.0, 2.0, 3.0]
    val = costs.GripperVelocityError((-1.0, 1.0)).value(PARAMS, x)
    assert val == pytest.approx(1.0 + 5.9**2, rel=1e-14)
    both = costs.SumOfTerms((costs.GripperPointError((1.6, 1.2)),
                             costs.GripperVelocityError((-1.0, 1.0))))
    assert both.value(PARAMS, x) == pytest.approx(3.4 + 1.0 + 5.9**2, rel=1e-14)

    # twist with theta = (0.1, 0.3, 0.2): 0.01 + 0.04 + 0.01
    x[:3] = [0.1, 0.3, 0.2]
    v, g, H = costs.TwistPenalty().derivatives(PARAMS, x, 2)
    assert v == pytest.approx(0.06, rel=1e-13)
    # d/dth = (2 th1 - 2 (th2 - th1), 2 (th2 - th1) - 2 (th3 - th2), 2 (th3 - th2))
    np.testing.assert_allclose(g[:3], [0.2 - 0.4, 0.4 + 0.2, -0.2], atol=1e-14)
    np.testing.assert_array_equal(g[3:], 0.0)
    np.testing.assert_allclose(H[:3, :3], [[4, -2, 0], [-2, 4, -2], [0, -2, 2]], atol=0)

    # state error
    target = tuple(float(i) for i in range(9))
    v, g, H = costs.StateError(target).derivatives(PARAMS, np.zeros(9), 2)
    assert v == sum(i * i for i in range(9))
    np.testing.assert_array_equal(g, -2.0 * np.arange(9))
    np.testing.assert_array_equal(H, 2.0 * np.eye(9))


def test_order_argument():
    x = random_states(np.random.default_rng(2), 4)
    for term in TERMS.values():
        v, g, H = term.derivatives(PARAMS, x, order=0)
        assert g is None and H is None
        v, g, H = term.derivatives(PARAMS, x, order=1)
        assert g is not None and H is None


# ----------------------------------------------------------------------- cost vectors
@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("gauss_newton", [False, True])
def test_compiled_cost_kernel_equals_numpy(gauss_newton):
    """The solver's compiled cost expansion is the numpy one (same kernel) to 1e-12."""
    import numba

    @numba.njit
    def compiled(x, spec, scale, k, gn):
        g = np.zeros(9)
        H = np.zeros((9, 9))
        v = costs._cost_kernel(x, spec, scale, k, 2, gn, g, H)
        return v, g, H

    rng = np.random.default_rng(4)
    X = random_states(rng, 20)
    for name in tasks.TASK_NAMES:
        task = tasks.make_task(name)
        for spec in (task.running_spec, task.terminal_spec):
            v, g, H = costs.cost_derivatives(PARAMS, spec, X, 2, gauss_newton, scale=1e-3)
            for n in range(len(X)):
                vc, gc, Hc = compiled(X[n], spec, 1e-3, PARAMS.constants, gauss_newton)
                assert vc == pytest.approx(v[n], rel=1e-12, abs=1e-300)
                np.testing.assert_allclose(gc, g[n], rtol=1e-12, atol=1e-12 * np.abs(g).max())
                np.testing.assert_allclose(Hc, H[n], rtol=1e-12, atol=1e-12 * np.abs(H).max())
            # and the environment's per-state value path
            assert costs.cost_derivatives(PARAMS, spec, X[0], 0)[0] == pytest.approx(
                v[0] / 1e-3, rel=1e-12, abs=1e-300)


def test_pack_layout_and_errors():
    spec = costs.pack([(costs.GripperPointError((1.6, 1.2)), 2.0), (costs.TwistPenalty(), 0.5)])
    assert spec.shape == (costs.SPEC_SIZE,)
    assert spec[costs.W_POINT] == 2.0 and tuple(spec[costs.POINT]) == (1.6, 1.2)
    assert spec[costs.W_TWIST] == 0.5 and spec[costs.W_STATE] == 0.0
    with pytest.raises(ValueError, match="one term of each kind"):
        costs.pack([(costs.GripperPointError((1.0, 1.0)), 1.0),
                    (costs.GripperPointError((2.0, 1.0)), 1.0)])
    # stacked parameters give one row per task
    stacked = costs.GripperPointError(np.array([[1.0, 1.0], [2.0, 0.5]])).spec(3.0)
    assert stacked.shape == (2, costs.SPEC_SIZE)
    np.testing.assert_array_equal(stacked[:, costs.POINT], [[1.0, 1.0], [2.0, 0.5]])
    assert np.all(stacked[:, costs.W_POINT] == 3.0)


class _Custom(costs.CostTerm):
    """A user-defined term without a cost-vector form: ``|th_0|^2``."""

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        g = np.zeros(x.shape)
        g[..., 0] = 2 * x[..., 0]
        H = np.zeros(x.shape + (9,))
        H[..., 0, 0] = 2.0
        return x[..., 0] ** 2, (g if order >= 1 else None), (H if order >= 2 else None)


def test_custom_terms_without_a_cost_vector_are_refused():
    """A task's cost is its two cost vectors (docs/tasks.md#derivatives-and-gauss-newton-hessians):
    a term without a cost-vector form, or two terms of one kind, cannot make a task."""
    params = ArmParams(dt=1e-2, horizon=0.2)
    task = tasks.make_task("reach_point", params)
    with pytest.raises(TypeError, match="_Custom has no cost-vector form"):
        task.replace(terminal=_Custom())
    with pytest.raises(ValueError, match="one term of each kind"):
        task.replace(running=costs.TwistPenalty(), w1=1.0)
    # a user subclass that gives its cost-vector slots is a cost like the built-in ones
    @dataclasses.dataclass(frozen=True)
    class Near(costs.CostTerm):
        def _slots(self, weight):
            return costs.GripperPointError((1.0, 1.0))._slots(weight)

    near = task.replace(terminal=Near())
    x = np.full(9, 0.5)
    assert near.terminal_cost(params, x) == pytest.approx(
        task.w_final * costs.GripperPointError((1.0, 1.0)).value(params, x), rel=1e-15)
