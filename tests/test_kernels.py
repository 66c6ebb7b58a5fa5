"""Tests of :mod:`arm_env.kernels`, the model's public kernel API, and of who imports it."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from arm_env import kernels, make_task
from arm_env.env import DIVERGENCE_LIMIT_MAX
from arm_env.params import ArmParams
from arm_env.tasks import STATE_BOUND, TASK_NAMES

PARAMS = ArmParams(dt=1e-2)
BASELINES = Path(kernels.__file__).resolve().parents[1] / "baselines"
# what baselines/ may import from arm_env besides arm_env.baselines and arm_env.kernels
ALLOWED = {"arm_env.params", "arm_env.tasks", "arm_env.validation", "arm_env.arrays",
           "arm_env.atomic", "arm_env.kinematics", "arm_env.scene"}
# every module of baselines/: the expert's and the reproduction's
EXPERT = tuple(sorted(p.name for p in BASELINES.glob("*.py") if p.name != "__init__.py"))


def _imports(path: Path) -> list[tuple[str, str]]:
    """``(module, name)`` of every ``from arm_env... import name`` in a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module == "arm_env":
            out += [(f"arm_env.{a.name}", "") for a in node.names]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("arm_env"):
            out += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, "") for a in node.names if a.name.startswith("arm_env")]
    return out


@pytest.mark.parametrize("path", sorted(BASELINES.glob("*.py")), ids=lambda p: p.name)
def test_baselines_import_no_private_name_of_arm_env(path: Path) -> None:
    for module, name in _imports(path):
        assert not name.startswith("_"), f"{path.name} imports the private {module}.{name}"
        assert not any(part.startswith("_") for part in module.split(".")), (path.name, module)


@pytest.mark.parametrize("name", EXPERT)
def test_the_expert_imports_the_model_only_through_the_kernel_module(name: str) -> None:
    for module, _ in _imports(BASELINES / name):
        if module.startswith("arm_env.baselines") or module == "arm_env.kernels":
            continue
        assert module in ALLOWED, f"{name} imports {module}; use arm_env.kernels"


def test_one_divergence_limit() -> None:
    """The model's limit bounds the states of tasks, the environment and the solver alike."""
    assert kernels.DIVERGENCE_LIMIT == STATE_BOUND == DIVERGENCE_LIMIT_MAX == 1e8
    x = np.zeros(9)
    assert kernels.within_limit(x, 1e8)
    x[4] = 1e8
    assert kernels.within_limit(x, 1e8)
    for bad in (np.nextafter(1e8, np.inf), -np.inf, np.nan):
        x[4] = bad
        assert not kernels.within_limit(x, 1e8)


def test_guarded_step_statuses_and_step() -> None:
    k, dt = PARAMS.constants, PARAMS.dt
    x = np.array([-1.4, -1.4, -1.4, 0.5, 0.0, -0.5, 1.0, 2.0, 3.0])
    fns = (kernels.guarded_step, kernels.uncompiled(kernels.guarded_step))
    for fn in fns:
        out = np.full(9, -7.0)
        assert fn(x, np.array([1.0, np.nan, 0.0]), k, dt, 10.0, 1e6, out) == \
            kernels.ACTION_NONFINITE
        assert fn(x, np.array([11.0, np.nan, 0.0]), k, dt, 10.0, 1e6, out) == \
            kernels.ACTION_BOUND  # the first bad entry decides
        np.testing.assert_array_equal(out, -7.0)  # nothing written
        u = np.array([1.0, -2.0, 3.0])
        assert fn(x, u, k, dt, 10.0, 1e6, out) == kernels.OK
        np.testing.assert_array_equal(out, kernels.step(x, u, k, dt, np.empty(9)))
        assert fn(x, u, k, dt, 10.0, 0.1, out) == kernels.DIVERGED


def test_accel_kernels_in_parts_are_the_whole_ones() -> None:
    """The backward pass's parts sharing the trigonometry give the Jacobian and Hessian."""
    rng = np.random.default_rng(0)
    k = PARAMS.constants
    for _ in range(5):
        x = rng.normal(0, 1, 9)
        p = rng.normal(0, 1, 3)
        cs = kernels.trig(x)
        am = kernels.accel_from_trig(x, k, cs)
        jac, hess = np.empty((3, 9)), np.empty((9, 9))
        acc = kernels.accel_jacobian_from(x, k, cs, am, jac)
        kernels.accel_hessian_from(x, p, k, jac, cs, am, hess)
        jac2 = np.empty((3, 9))
        acc2 = kernels.accel_jacobian(x, k, jac2)
        np.testing.assert_array_equal(jac, jac2)
        np.testing.assert_array_equal(acc, acc2)
        np.testing.assert_array_equal(hess, kernels.accel_hessian(x, p, k, jac2, np.empty((9, 9))))
        np.testing.assert_array_equal(np.asarray(acc), np.asarray(kernels.acceleration(x, k)[:3]))


@pytest.mark.parametrize("name", TASK_NAMES)
def test_cost_kernels_of_the_packed_cost(name: str) -> None:
    """``J`` of a trajectory, the per-step costs and the effort's derivatives, all from the
    task's two cost vectors, agree with the Task's methods."""
    task = make_task(name, PARAMS)
    rng = np.random.default_rng(1)
    U = rng.normal(0, 5, (PARAMS.n_steps, 3))
    X = kernels.rollout(PARAMS, np.asarray(task.x_start), U)
    k, dt = PARAMS.constants, PARAMS.dt
    run, term = task.running_spec, task.terminal_spec
    J = kernels.trajectory_cost(X, U, run, term, k, dt)
    assert J == pytest.approx(float(task.total_cost(PARAMS, X, U)), rel=1e-13)
    running, effort = kernels.stage_cost(X[3], U[3], run, k)
    assert running == pytest.approx(float(task.running_cost(PARAMS, X[3])), rel=1e-14, abs=0)
    assert effort == float(task.effort_cost(U[3]))
    assert kernels.cost_value(X[-1], term, k) == pytest.approx(
        float(task.terminal_cost(PARAMS, X[-1])), rel=1e-14)
    g = np.zeros(3)
    value = kernels.effort(U[3], run, dt, 1, g)
    assert value == pytest.approx(task.w2 * dt * (U[3] ** 2).sum(), rel=1e-15)
    np.testing.assert_allclose(g, 2 * task.w2 * dt * U[3], rtol=1e-15)
    assert kernels.effort_hessian(run, dt) == 2 * task.w2 * dt
    assert kernels.effort_hessian(term, dt) == 0.0
