"""Optimality of iLQR's solutions on the discrete problem (3.4)-(3.5), checked independently.

* the adjoint gradient (:mod:`arm_env.baselines.adjoint`) against central finite differences;
* from iLQR's solution, L-BFGS on the exact gradient and IPOPT on a separate CasADi model find
  no cost lower by more than ``1e-6`` relative, and ``|dJ/du|`` there is tiny relative to
  ``|dJ/du(0)|``; a solution stopped after 3 iterations fails both checks;
* the solution's controls replayed through ``ArmHoldingRod-v0`` return exactly ``-J``.

Short horizon (``dt = 1e-2``, ``N = 100``) to stay fast. By default the solutions come from iLQR
from zero control (:func:`~arm_env.baselines.ilqr.solve_batch`, one call for all
tasks, about 1 s); ``ARM_ROD_TEST_EXPERT=1`` uses the multi-start expert instead (about 30 s).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from arm_env import TASK_NAMES, ArmParams, make_task
from arm_env.baselines.adjoint import cost_and_gradient, relative_gradient_norm
from arm_env.baselines.expert import solve_experts
from arm_env.baselines.ilqr import ILQRConfig, ILQRSolution, solve, solve_batch
from arm_env.baselines.verify import verify_optimality
from arm_env.costs import ObstacleBarrier
from arm_env.dynamics import gripper_position, rollout

SHORT = ArmParams(dt=1e-2)  # N = 100
IMPROVEMENT_TOL = 1e-6
# |dJ/du(u*)| / |dJ/du(0)|. Measured at dt = 1e-2 (N = 100): converged iLQR (stop "expected")
# 5e-9 .. 7e-7 (the largest: reach_speed, which creeps along a plateau), the expert 4e-9 ..
# 3e-8; stopped after 3 iterations 0.9 .. 10, after 20 iterations 1e-2 .. 2; the thesis's stop
# rule (4.1) with eps = 1e-2 1.6e-6 (reach_state) .. 2e-2 (reach_speed).
GRADIENT_TOL = 1e-5


@pytest.fixture(scope="module")
def solutions() -> dict[str, ILQRSolution]:
    tasks = [make_task(name, SHORT) for name in TASK_NAMES]
    if os.environ.get("ARM_ROD_TEST_EXPERT") == "1":
        sols = solve_experts(tasks, SHORT)
    else:
        sols = solve_batch(tasks, SHORT)
    return dict(zip(TASK_NAMES, sols))


# ----------------------------------------------------------------------- adjoint gradient
def _central_differences(task, params, u: np.ndarray, h: float = 1e-5) -> np.ndarray:
    fd = np.zeros_like(u)
    for i in range(u.shape[0]):
        for j in range(3):
            up, um = u.copy(), u.copy()
            up[i, j] += h
            um[i, j] -= h
            fd[i, j] = (cost_and_gradient(task, params, up)[0]
                        - cost_and_gradient(task, params, um)[0]) / (2 * h)
    return fd


def _gradient_tasks():
    params = ArmParams(dt=1e-2, horizon=0.2)
    for name in TASK_NAMES:
        for preset in ("default", "thesis"):
            yield pytest.param(make_task(name, params, preset=preset), params,
                               id=f"{name}-{preset}")
    # obstacles right beside the start gripper: the barrier's s^-2 branch and, inside the
    # circle, its quadratic continuation (both must be differentiated exactly)
    e = gripper_position(params, np.array([-1.4, -1.4, -1.4] + [0.0] * 6))
    for offset, tag in ((0.36, "outside"), (0.2, "inside")):
        obs = (float(e[0] + offset), float(e[1]), 0.3)
        # make_task refuses a start inside the obstacle; build that case from a valid task
        task = make_task("obstacle", params, obstacle=(obs[0] + 1.0, obs[1], 0.3), w1=1.0)
        task = task.replace(obstacle=obs, running=ObstacleBarrier(obs[:2], obs[2]))
        yield pytest.param(task, params, id=f"obstacle-near-{tag}")
    yield pytest.param(make_task("reach_state", params.replace(inertia="thesis")),
                       params.replace(inertia="thesis"), id="reach_state-thesis-inertia")


@pytest.mark.parametrize(("task", "params"), list(_gradient_tasks()))
def test_adjoint_gradient_matches_finite_differences(task, params) -> None:
    rng = np.random.default_rng(0)
    u = rng.normal(0.0, 5.0, (params.n_steps, 3))
    J, grad = cost_and_gradient(task, params, u)
    states = rollout(params, np.asarray(task.x_start), u)
    assert J == pytest.approx(float(task.total_cost(params, states, u)), rel=1e-13)
    fd = _central_differences(task, params, u)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(grad, fd, rtol=0, atol=2e-5 * scale)


def test_gradient_rejects_bad_shape() -> None:
    task = make_task("reach_point", SHORT)
    with pytest.raises(ValueError, match="shape"):
        cost_and_gradient(task, SHORT, np.zeros((SHORT.n_steps + 1, 3)))


@pytest.mark.parametrize("scale", [1e5, 1e12])
def test_gradient_of_diverging_rollout_is_inf(scale: float) -> None:
    task = make_task("reach_point", SHORT)
    J, grad = cost_and_gradient(task, SHORT, np.full((SHORT.n_steps, 3), scale))
    assert J == np.inf and np.all(np.isnan(grad))


# ----------------------------------------------------------------------- optimality
@pytest.mark.parametrize("name", TASK_NAMES)
def test_lbfgs_finds_nothing_lower(solutions, name: str) -> None:
    sol = solutions[name]
    res = verify_optimality(sol, "lbfgs")
    assert res.cost_expert == pytest.approx(sol.cost, rel=1e-12)
    assert res.relative_improvement <= IMPROVEMENT_TOL, (
        f"L-BFGS lowered J from {res.cost_expert!r} to {res.cost!r} "
        f"({res.relative_improvement:.2e} relative): iLQR did not converge")
    assert res.passed()
    assert res.relative_gradient < GRADIENT_TOL, res


@pytest.mark.parametrize("name", TASK_NAMES)
def test_early_stopped_solution_fails(name: str) -> None:
    """The checks have teeth: iLQR stopped after 3 iterations fails both."""
    task = make_task(name, SHORT)
    early = solve(task, SHORT, config=ILQRConfig(max_iter=3))
    assert early.stop_reason == "max_iter"
    _, _, rel = relative_gradient_norm(task, SHORT, early.controls)
    assert rel > 100 * GRADIENT_TOL
    res = verify_optimality(early, "lbfgs", max_iter=200)
    assert res.relative_improvement > 1e-2
    assert not res.passed()


@pytest.mark.parametrize("name", TASK_NAMES)
def test_ipopt_finds_nothing_lower(solutions, name: str) -> None:
    pytest.importorskip("casadi")
    sol = solutions[name]
    res = verify_optimality(sol, "ipopt")
    # the separate CasADi model agrees with the package's model and cost
    assert res.extra["casadi_cost_rel_diff"] < 1e-12
    assert res.extra["casadi_max_defect"] < 1e-12
    assert res.relative_improvement <= IMPROVEMENT_TOL, res
    assert np.isfinite(res.cost)


def test_verify_rejects_unknown_method(solutions) -> None:
    with pytest.raises(ValueError, match="unknown method"):
        verify_optimality(solutions["reach_point"], "newton")


# ----------------------------------------------------------------------- environment replay
@pytest.mark.parametrize("name", TASK_NAMES)
def test_env_return_is_minus_cost(solutions, name: str) -> None:
    gym = pytest.importorskip("gymnasium")
    try:
        import arm_env.env  # noqa: F401
    except ModuleNotFoundError as exc:  # pragma: no cover - the env is written separately
        if exc.name == "arm_env.env":
            pytest.skip("arm_env.env (ArmHoldingRod-v0) is not written yet")
        raise
    sol = solutions[name]
    env = gym.make("ArmHoldingRod-v0", task=name, dt=SHORT.dt)
    env.reset(seed=0)
    assert env.unwrapped.task == sol.task
    ret, terminated, steps = 0.0, False, 0
    while not terminated:
        obs, reward, terminated, truncated, info = env.step(sol.controls[steps])
        assert not truncated
        ret += reward
        steps += 1
    env.close()
    assert steps == SHORT.n_steps
    assert ret == pytest.approx(-sol.cost, rel=1e-12)
    np.testing.assert_allclose(obs, sol.states[-1], rtol=0, atol=1e-12)
