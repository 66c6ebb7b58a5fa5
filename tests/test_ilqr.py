"""iLQR (thesis §4): configuration, backends, line search and stop rules, batching, and
problems whose optimum is known.

Short horizons (``dt = 1e-2``) keep every test fast; the full ``N = 1000`` problems are in
``scripts/verify_optimality.py`` and ``benchmarks/ilqr_speed.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_ilqr import ReferencePasses, reference_solve

from arm_env import TASK_NAMES, ArmParams, make_task, sample_task
from arm_env._jit import HAVE_NUMBA
from arm_env.baselines.adjoint import cost_and_gradient, relative_gradient_norm
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve, solve_batch
from arm_env.dynamics import rollout

SHORT = ArmParams(dt=1e-2)  # N = 100
STOP_REASONS = {"max_iter", "thesis_eps", "expected_decrease", "cost_change", "regularization",
                "line_search"}


@pytest.fixture(scope="module")
def short_solutions() -> dict[str, ILQRSolution]:
    tasks = [make_task(name, SHORT) for name in TASK_NAMES]
    return dict(zip(TASK_NAMES, solve_batch(tasks, SHORT)))


# ----------------------------------------------------------------------- configuration
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"stop": "never"}, "unknown stop rule"),
    ({"gamma": 1.0}, "gamma"),
    ({"gamma": 0.0}, "gamma"),
    ({"xi1": 0.0}, "xi1"),
    ({"xi1": 0.5, "xi2": 0.9}, "xi1"),
    ({"eps": 0.0}, "eps"),
    ({"expected_tol": -1.0}, "expected_tol"),
    ({"mu": 0.0}, "mu"),
    ({"eta_min": 0.0}, "eta_min"),
    ({"mu_max": -1.0}, "mu_max"),
    ({"mu_growth": 1.0}, "mu_growth"),
    ({"max_iter": -1}, "max_iter"),
    ({"regularization": "both"}, "regularization"),
    ({"hessian": "bfgs"}, "hessian"),
    ({"backend": "cuda"}, "backend"),
    ({"threads": -1}, "threads"),
])
def test_config_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ILQRConfig(**kwargs)


def test_config_defaults_are_the_thesis() -> None:
    cfg = ILQRConfig()
    assert (cfg.eps, cfg.mu, cfg.xi1, cfg.xi2) == (1e-2, 1e-8, 0.1, 10.0)  # (4.1), (4.12), (4.13)
    assert 0 < cfg.gamma < 1


# ----------------------------------------------------------------------- inputs
def test_bad_initial_controls_raise() -> None:
    task = make_task("reach_point", SHORT)
    n = SHORT.n_steps
    with pytest.raises(ValueError, match="shape"):
        solve(task, SHORT, initial_controls=np.zeros((n - 1, 3)))
    with pytest.raises(ValueError, match="shape"):
        solve(task, SHORT, initial_controls=np.zeros((n, 2)))
    bad = np.zeros((n, 3))
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        solve(task, SHORT, initial_controls=bad)
    bad[7, 1] = np.inf
    with pytest.raises(ValueError, match="NaN or inf"):
        solve(task, SHORT, initial_controls=bad)
    with pytest.raises(ValueError, match="initial controls"):
        solve_batch([task, task], SHORT, initial_controls=[None])
    with pytest.raises(TypeError, match="Task"):
        solve_batch(["reach_point"], SHORT)  # type: ignore[list-item]
    assert solve_batch([], SHORT) == []


def test_stacked_task_is_refused_with_a_clear_error() -> None:
    """A task whose parameters are stacked (as the vector env builds them) is not one problem."""
    from arm_env.costs import GripperPointError

    task = make_task("reach_point", SHORT).replace(
        terminal=GripperPointError(np.array([[1.6, 1.2], [1.0, 2.0]])))
    with pytest.raises(ValueError, match="stacked"):
        solve(task, SHORT)


@pytest.mark.parametrize("backend", [
    "numpy",
    pytest.param("numba", marks=[
        pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")]),
])
@pytest.mark.parametrize("scale", [1e5, 1e12])
def test_diverging_initial_controls_raise(backend: str, scale: float) -> None:
    task = make_task("reach_point", SHORT)
    with pytest.raises(ValueError, match="diverge"), np.errstate(all="ignore"):
        solve(task, SHORT, initial_controls=np.full((SHORT.n_steps, 3), scale),
              config=ILQRConfig(backend=backend))


# ----------------------------------------------------------------------- solution contents
@pytest.mark.parametrize("name", TASK_NAMES)
def test_solution_is_consistent(short_solutions, name: str) -> None:
    sol = short_solutions[name]
    n = SHORT.n_steps
    assert sol.controls.shape == (n, 3) and sol.states.shape == (n + 1, 9)
    assert sol.gains.shape == (n, 3, 9)
    np.testing.assert_allclose(sol.states, rollout(SHORT, np.asarray(sol.task.x_start),
                                                   sol.controls), rtol=0, atol=1e-12)
    assert sol.cost == pytest.approx(float(sol.task.total_cost(SHORT, sol.states, sol.controls)),
                                     rel=1e-13)
    assert sol.cost == pytest.approx(sum(sol.cost_terms.values()), rel=1e-12)
    assert sol.cost_history[-1] == sol.cost
    assert len(sol.cost_history) == sol.iterations + 1
    assert sol.stop_reason in {"expected_decrease", "cost_change"}
    assert sol.start == "zeros"


@pytest.mark.parametrize("name", TASK_NAMES)
def test_cost_history_non_increasing(short_solutions, name: str) -> None:
    hist = np.asarray(short_solutions[name].cost_history)
    assert np.all(np.diff(hist) <= 0.0), hist
    assert hist[-1] < hist[0]


# ----------------------------------------------------------------------- backends
@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (or ARM_ROD_NUMBA=0)")
@pytest.mark.parametrize("second_order", [True, False], ids=["ddp", "ilqr"])
@pytest.mark.parametrize("name", ["reach_point", "obstacle", "reach_state"])
def test_solver_agrees_with_the_numpy_reference(name: str, second_order: bool) -> None:
    """The solver's iteration on its compiled passes and on the independent numpy passes of
    tests/reference_ilqr.py: identical iterations and final cost to 1e-9 relative.

    (Not ``reach_speed``: it creeps along a plateau for ~300 iterations, where rounding
    differences of 1e-16 change the iteration count by a few.)
    """
    task = make_task(name, SHORT)
    a = solve(task, SHORT, config=ILQRConfig(backend="numba", second_order=second_order))
    b = reference_solve(task, SHORT, config=ILQRConfig(second_order=second_order))
    assert a.iterations == b.iterations
    assert a.stop_reason == b.stop_reason
    assert a.cost == pytest.approx(b.cost, rel=1e-9)
    # the early, large costs carry their round-off (1e-16 of J_0 ~ 1e6 on reach_state) into
    # the later, small ones; numpy sums DDP's term as sum_r (dt v_r) H_r, numba as H(dt v).
    # How far it grows depends on the CPU's kernels: under 1e-12 J_0 where the test was written,
    # 1.8e-12 J_0 at iteration 17 of reach_state-ddp on an AMD EPYC (numpy dispatches other
    # SIMD kernels there); the final cost above agrees to 1e-9 on both.
    np.testing.assert_allclose(a.cost_history, b.cost_history, rtol=1e-9,
                               atol=1e-11 * a.cost_history[0])
    np.testing.assert_allclose(a.controls, b.controls, rtol=0,
                               atol=1e-6 * np.abs(a.controls).max())


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed (or ARM_ROD_NUMBA=0)")
@pytest.mark.parametrize("name", ["reach_point", "obstacle"])
def test_uncompiled_passes_are_the_compiled_ones(name: str) -> None:
    """``backend="numpy"`` runs the same passes in the interpreter (what runs without numba):
    the same iterations and costs (only the transcendental functions may round apart)."""
    params = ArmParams(dt=1e-2, horizon=0.3)
    task = make_task(name, params)
    a = solve(task, params, config=ILQRConfig(backend="numba"))
    b = solve(task, params, config=ILQRConfig(backend="numpy"))
    assert (a.iterations, a.stop_reason) == (b.iterations, b.stop_reason)
    assert a.second_order_iterations == b.second_order_iterations
    np.testing.assert_allclose(a.cost_history, b.cost_history, rtol=1e-12)
    np.testing.assert_allclose(a.gains, b.gains, rtol=0, atol=1e-9 * np.abs(a.gains).max())


@pytest.mark.parametrize("name", ["reach_point", "obstacle"])
def test_second_order_term_gives_quadratic_convergence(name: str) -> None:
    """Near a minimum one DDP step shrinks the cost gap superlinearly, one iLQR step linearly.

    From the optimum with controls perturbed by ``s`` (relative), the gap after one iteration
    over the gap before is ``O(s^2)`` with DDP's term ``sum_i v'_i f_i,xx`` (Newton's method)
    and constant without it (Gauss-Newton): a wrong or missing term fails this.
    """
    params = ArmParams(dt=1e-2, horizon=0.3)
    task = make_task(name, params)
    ref = solve(task, params, config=ILQRConfig(expected_tol=1e-15))
    noise = np.random.default_rng(0).normal(size=ref.controls.shape)
    ratios = {}
    for scale in (1e-2, 1e-3):
        u0 = ref.controls + scale * np.abs(ref.controls).max() * noise
        gap0 = cost_and_gradient(task, params, u0)[0] - ref.cost
        for so in (True, False):
            one = solve(task, params, u0, ILQRConfig(max_iter=1, second_order=so))
            assert one.iterations == 1
            ratios[scale, so] = (one.cost - ref.cost) / gap0
    assert ratios[1e-3, True] < 1e-6 and ratios[1e-2, True] < 1e-4
    assert ratios[1e-2, True] / ratios[1e-3, True] > 10  # superlinear
    for scale in (1e-2, 1e-3):  # linear: the same rate at both scales
        assert 1e-4 < ratios[scale, False] < 0.1
    assert ratios[1e-3, False] == pytest.approx(ratios[1e-2, False], rel=0.5)


def test_second_order_term_halves_the_iterations() -> None:
    """On the Fig. 3 problem (short horizon) DDP and the thesis's iLQR reach the same minimum;
    DDP in at most half the iterations."""
    params = ArmParams(dt=1e-2, inertia="physical")
    task = make_task("reach_state", params, preset="thesis")
    ddp = solve(task, params)
    ilqr = solve(task, params, config=ILQRConfig(second_order=False))
    assert ddp.cost == pytest.approx(ilqr.cost, rel=1e-7)
    assert 2 * ddp.iterations <= ilqr.iterations
    assert 0 < ddp.second_order_iterations <= ddp.iterations
    assert ilqr.second_order_iterations == 0


# ----------------------------------------------------------------------- stop rules
def test_stop_reasons() -> None:
    task = make_task("reach_point", SHORT)
    none = solve(task, SHORT, config=ILQRConfig(max_iter=0))
    assert (none.stop_reason, none.iterations) == ("max_iter", 0)
    assert np.all(none.controls == 0.0) and none.cost_history == [none.cost]
    few = solve(task, SHORT, config=ILQRConfig(max_iter=2))
    assert (few.stop_reason, few.iterations) == ("max_iter", 2)
    thesis = solve(task, SHORT, config=ILQRConfig(stop="thesis"))
    assert thesis.stop_reason == "thesis_eps"
    expected = solve(task, SHORT, config=ILQRConfig(stop="expected"))
    assert expected.stop_reason in {"expected_decrease", "cost_change"}
    for sol in (none, few, thesis, expected):
        assert sol.stop_reason in STOP_REASONS


@pytest.mark.parametrize("name", ["reach_point", "reach_state", "obstacle"])
def test_thesis_rule_stops_earlier_than_expected_rule(name: str) -> None:
    """(4.1) ``|dJ| < eps`` stops once a step gains less than eps = 1e-2; the expected-decrease
    rule goes on to a stationary point (docs/decisions.md#e8-the-stop-rule-fires-on-plateaus)."""
    task = make_task(name, SHORT)
    thesis = solve(task, SHORT, config=ILQRConfig(stop="thesis"))
    expected = solve(task, SHORT, config=ILQRConfig(stop="expected"))
    assert thesis.iterations <= expected.iterations
    # the expected rule continues the same iterates: the thesis's path is a prefix of its path
    np.testing.assert_allclose(expected.cost_history[: len(thesis.cost_history)],
                               thesis.cost_history, rtol=1e-12)
    assert abs(thesis.cost_history[-2] - thesis.cost_history[-1]) < thesis_eps(thesis)
    assert all(abs(a - b) >= 1e-2 for a, b in zip(thesis.cost_history[:-2],
                                                    thesis.cost_history[1:-1]))
    assert expected.cost <= thesis.cost
    assert relative_gradient_norm(task, SHORT, expected.controls)[2] <= \
        relative_gradient_norm(task, SHORT, thesis.controls)[2]


def thesis_eps(sol: ILQRSolution) -> float:
    return ILQRConfig().eps


# ----------------------------------------------------------------------- batching
def test_solve_batch_equals_solving_each_alone() -> None:
    rng = np.random.default_rng(3)
    tasks = [make_task(name, SHORT) for name in ("reach_point", "obstacle", "reach_state")]
    tasks += [sample_task("reach_point", rng, SHORT), sample_task("reach_state", rng, SHORT)]
    inits = [None, None, None, rng.normal(0, 1, (SHORT.n_steps, 3)), None]
    batch = solve_batch(tasks, SHORT, inits)
    for task, init, b in zip(tasks, inits, batch):
        alone = solve(task, SHORT, initial_controls=init)
        assert b.iterations == alone.iterations
        assert b.stop_reason == alone.stop_reason
        assert b.cost == pytest.approx(alone.cost, rel=1e-12)
        np.testing.assert_allclose(b.controls, alone.controls, rtol=0, atol=1e-9)
        assert b.start == ("zeros" if init is None else "given")


# ----------------------------------------------------------------------- known optima
def test_known_optimum_rest_without_gravity() -> None:
    """``g = 0``, target = the start state: the arm at rest is optimal, ``J = 0``, ``u = 0``."""
    params = ArmParams(g=0.0, dt=1e-2, horizon=0.3)
    x0 = (-1.4, -1.4, -1.4, 0, 0, 0, 0, 0, 0)
    task = make_task("reach_state", params, x_start=x0, target_state=x0)
    at_zero = solve(task, params)
    assert at_zero.cost == 0.0 and at_zero.iterations == 0
    assert at_zero.stop_reason == "expected_decrease"
    np.testing.assert_array_equal(at_zero.controls, 0.0)
    # from a disturbed start iLQR comes back to the optimum
    u0 = np.random.default_rng(0).normal(0.0, 2.0, (params.n_steps, 3))
    sol = solve(task, params, initial_controls=u0)
    J0 = cost_and_gradient(task, params, u0)[0]
    assert sol.cost < 1e-10 * J0
    assert np.abs(sol.controls).max() < 1e-4 * np.abs(u0).max()


@pytest.mark.parametrize("name", ["reach_point", "reach_state", "reach_speed"])
def test_tiny_horizon_matches_scipy(name: str) -> None:
    """A tiny horizon (N = 8): nearly linear dynamics, an almost LQ problem with one minimum;
    iLQR and scipy's BFGS (exact adjoint gradient) from zero control agree."""
    from scipy.optimize import minimize

    params = ArmParams(dt=1e-2, horizon=0.08)
    task = make_task(name, params)
    sol = solve(task, params)
    n = params.n_steps

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        J, g = cost_and_gradient(task, params, z.reshape(n, 3))
        return J, g.ravel()

    res = minimize(fun, np.zeros(3 * n), jac=True, method="BFGS",
                   options={"gtol": 1e-10, "maxiter": 10000})
    assert sol.cost <= res.fun * (1 + 1e-9)
    assert sol.cost == pytest.approx(res.fun, rel=1e-8)
    np.testing.assert_allclose(sol.controls, res.x.reshape(n, 3), rtol=0,
                               atol=1e-4 * np.abs(sol.controls).max())


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_threaded_batches_give_the_same_solutions() -> None:
    """Problems solved on 1, 2 or 3 threads: identical iterations, costs and controls."""
    rng = np.random.default_rng(11)
    tasks = [sample_task(name, rng, SHORT) for name in TASK_NAMES for _ in range(2)]
    ref = solve_batch(tasks, SHORT, config=ILQRConfig(parallel=False))
    for cfg in (ILQRConfig(parallel=True, threads=2), ILQRConfig(threads=3)):
        for a, b in zip(ref, solve_batch(tasks, SHORT, config=cfg), strict=True):
            assert b.iterations == a.iterations
            assert b.cost == a.cost
            np.testing.assert_array_equal(b.controls, a.controls)


# ----------------------------------------------------------------------- the passes
def _expansion_point(name: str, params: ArmParams):
    """A trajectory a few iterations into a solve (away from the optimum and from zero)."""
    task = make_task(name, params)
    sol = solve(task, params, config=ILQRConfig(max_iter=3))
    return task, sol.states, sol.controls


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("name", ["reach_point", "reach_speed", "obstacle", "reach_state"])
def test_one_pass_agrees_between_backends_in_every_mode(name: str) -> None:
    """The compiled fused pass and the numpy pass of tests/reference_ilqr.py: same failure
    step, gains and expected decrease to rounding, for both regularizations, both Hessians,
    with and without DDP's term, at several mu (a single pass: no chaotic amplification over
    iterations)."""
    from arm_env.baselines.ilqr import _Passes

    task, X, U = _expansion_point(name, SHORT)
    for reg in ("control", "state"):
        for hessian in ("exact", "gauss_newton"):
            cfg = ILQRConfig(regularization=reg, hessian=hessian)
            fast, ref = _Passes(task, SHORT, cfg, True), ReferencePasses(task, SHORT, cfg)
            for second_order in (True, False):
                for mu in (1e-8, 1e-3, 10.0):
                    a = fast.backward(X, U, mu, second_order)
                    b = ref.backward(X, U, mu, second_order)
                    assert a[2] == b[2], (reg, hessian, second_order, mu)
                    scale = max(1.0, np.abs(b[0]).max())
                    np.testing.assert_allclose(a[0], b[0], rtol=0, atol=1e-9 * scale)
                    np.testing.assert_allclose(a[1], b[1], rtol=0,
                                               atol=1e-9 * max(1.0, np.abs(b[1]).max()))
                    assert a[3] == pytest.approx(b[3], rel=1e-9, abs=1e-12)
                    assert a[4] == pytest.approx(b[4], rel=1e-9, abs=1e-12)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_pass_wrappers_check_their_inputs() -> None:
    """numba does not check bounds: the wrappers refuse wrong shapes and types clearly."""
    from arm_env.baselines.forward import forward_pass_arm
    from arm_env.baselines.riccati import backward_pass_arm

    task, X, U = _expansion_point("reach_point", SHORT)
    rs, ts = task.running_spec, task.terminal_spec
    with pytest.raises(ValueError, match="X must have shape"):
        backward_pass_arm(X[:-1], U, rs, ts, SHORT)
    with pytest.raises(ValueError, match="term_spec"):
        backward_pass_arm(X, U, rs, ts[:12], SHORT)
    with pytest.raises(ValueError, match="run_spec"):
        backward_pass_arm(X, U, None, ts, SHORT)
    K = np.zeros((SHORT.n_steps, 3, 9))
    with pytest.raises(ValueError, match="K must have shape"):
        forward_pass_arm(X[0], X, U, K[:-5], U * 0, 1.0, rs, ts, SHORT)
    with pytest.raises(ValueError, match="x0"):
        forward_pass_arm(X[0, :3], X, U, K, U * 0, 1.0, rs, ts, SHORT)
    # lists are converted, not misread
    Xl = forward_pass_arm(list(X[0]), X, U, K, U * 0, 1.0, rs, ts, SHORT)[0]
    np.testing.assert_allclose(Xl, X, rtol=0, atol=1e-12 * np.abs(X).max())
    from arm_env.costs import cost_derivatives

    with pytest.raises(ValueError, match="cost vector"):
        cost_derivatives(SHORT, ts[:12], X[0], 0)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_failed_pass_returns_zero_gains_before_the_failing_step() -> None:
    """As the numpy pass: steps not reached are zero, never leftover memory."""
    from arm_env.baselines.ilqr import _Passes

    task, X, U = _expansion_point("obstacle", SHORT)
    cfg = ILQRConfig()
    a = _Passes(task, SHORT, cfg, True).backward(X, U, -1.0, False)  # mu < 0: Q_uu + mu I fails
    b = ReferencePasses(task, SHORT, cfg).backward(X, U, -1.0, False)
    assert a[2] == b[2] >= 0
    np.testing.assert_array_equal(a[0][: a[2] + 1], 0.0)
    np.testing.assert_array_equal(a[1][: a[2] + 1], 0.0)


def test_gains_belong_to_the_returned_trajectory() -> None:
    """Whatever the stop rule, ``gains`` come from a pass along the returned states/controls."""
    from arm_env.baselines.ilqr import _Passes

    task = make_task("reach_point", SHORT)
    for cfg in (ILQRConfig(stop="thesis"), ILQRConfig(stop="thesis", second_order=False)):
        sol = solve(task, SHORT, config=cfg)
        assert sol.stop_reason == "thesis_eps"
        passes = _Passes(task, SHORT, cfg)
        # DDP's pass at the floor mu (if configured), else the iLQR pass
        for second_order in (True, False) if cfg.second_order else (False,):
            fresh = passes.backward(sol.states, sol.controls, cfg.mu, second_order)
            if fresh[2] < 0:
                break
        assert fresh[2] < 0
        np.testing.assert_allclose(sol.gains, fresh[0], rtol=0,
                                   atol=1e-9 * np.abs(fresh[0]).max())
    # the stop by the expected decrease keeps the gains of its own pass, along the final iterate
    sol = solve(task, SHORT)
    assert sol.stop_reason == "expected_decrease"
    early = solve(task, SHORT, config=ILQRConfig(max_iter=sol.iterations))
    np.testing.assert_array_equal(early.states, sol.states)


def test_history_and_second_order_bookkeeping() -> None:
    task = make_task("obstacle", SHORT)
    sol = solve(task, SHORT, config=ILQRConfig(keep_history=True))
    assert len(sol.state_history) == sol.iterations + 1 == len(sol.cost_history)
    np.testing.assert_array_equal(sol.state_history[-1], sol.states)
    # the fallback to the iLQR pass fires on this task, and DDP's term is used most of the time
    assert 0 < sol.second_order_iterations < sol.iterations


def test_stacked_task_is_refused_on_the_numpy_path_too() -> None:
    from arm_env.costs import GripperPointError

    task = make_task("reach_point", SHORT).replace(
        terminal=GripperPointError(np.array([[1.6, 1.2], [1.0, 2.0]])))
    with pytest.raises(ValueError, match="stacked"):
        solve(task, SHORT, config=ILQRConfig(backend="numpy"))


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_action_hessians_are_the_closed_loop_curvature_of_one_control() -> None:
    """``action_hessians``: ``Q_uu`` of step ``k`` is the second derivative of ``J`` in the
    control of step ``k`` when the later controls follow the pass's feedback law (central
    differences through the solver's own forward pass); at the last step of ``reach_state``
    it is ``(2 w2 dt + 2 w_final dt^2) I``, the effort's and the final torques' curvature."""
    from arm_env.baselines.forward import forward_pass_arm
    from arm_env.baselines.riccati import action_hessians, backward_pass_arm

    task = sample_task("reach_state", np.random.default_rng(3), params=SHORT)
    sol = solve(task, SHORT)
    X, U = sol.states, sol.controls
    quu = action_hessians(X, U, task, SHORT)
    assert quu.shape == (SHORT.n_steps, 3, 3)
    np.testing.assert_array_equal(quu, quu.transpose(0, 2, 1))
    assert np.linalg.eigvalsh(quu).min() > 0
    dt = SHORT.dt
    np.testing.assert_allclose(quu[-1], (2 * task.w2 * dt + 2 * task.w_final * dt ** 2)
                               * np.eye(3), rtol=1e-9)
    rs, ts = task.running_spec, task.terminal_spec
    K = backward_pass_arm(X, U, rs, ts, SHORT)[0]
    eps = 1e-2
    for k in (SHORT.n_steps // 2, SHORT.n_steps - 2):
        for i in range(3):
            costs = []
            for s in (1.0, -1.0, 0.0):
                d = np.zeros_like(U)
                d[k, i] = s * eps
                costs.append(forward_pass_arm(X[0], X, U, K, d, 1.0, rs, ts, SHORT)[3])
            fd = (costs[0] + costs[1] - 2 * costs[2]) / eps ** 2
            assert fd == pytest.approx(quu[k, i, i], rel=1e-3)
