"""Property tests (hypothesis): across the whole accepted ranges, extremes included, every
reward, observation and cost is finite ("never a NaN or inf"), and every solve ends.

Configurations are drawn from the documented ranges of :class:`~arm_env.params.ArmParams`,
:class:`~arm_env.tasks.Task` / :func:`~arm_env.tasks.make_task`,
:class:`~arm_env.env.EnvConfig` and :class:`~arm_env.baselines.ilqr.ILQRConfig`; the
environment is stepped with extreme admissible actions (``+-action_bound``). Horizons are a
few steps, so each example is fast.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from arm_env import dynamics  # noqa: E402
from arm_env.baselines.ilqr import ILQRConfig, solve  # noqa: E402
from arm_env.env import (  # noqa: E402
    ACTION_BOUND_MAX,
    DIVERGENCE_LIMIT_MAX,
    DIVERGENCE_PENALTY_MAX,
    ArmHoldingRodEnv,
)
from arm_env.params import (  # noqa: E402
    DT_RANGE,
    G_RANGE,
    LENGTH_RANGE,
    MASS_RANGE,
    ArmParams,
)
from arm_env.tasks import (  # noqa: E402
    DELTA_RANGE,
    OBSTACLE_BOUND,
    STATE_BOUND,
    SUCCESS_RADIUS_MAX,
    TASK_NAMES,
    VELOCITY_BOUND,
    WEIGHT_MAX,
    Task,
    make_task,
)
from arm_env.vector_env import ArmHoldingRodVectorEnv  # noqa: E402

PROPS = settings(max_examples=40, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def log_range(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Log-uniform in ``[lo, hi]`` (``lo > 0``), the ends themselves drawn often."""
    inner = st.floats(math.log10(lo), math.log10(hi)).map(lambda e: min(hi, max(lo, 10.0**e)))
    return st.one_of(st.sampled_from([lo, hi]), inner)


def signed(bound: float) -> st.SearchStrategy[float]:
    """A real number in ``[-bound, bound]`` on a log scale, with ``0`` and the ends."""
    mag = st.one_of(st.just(0.0), log_range(1e-6, bound))
    return st.tuples(mag, st.booleans()).map(lambda t: -t[0] if t[1] else t[0])


def weight(positive: bool = False) -> st.SearchStrategy[float]:
    lo = 5e-324 if positive else 0.0
    base = log_range(1e-12, WEIGHT_MAX)
    return st.one_of(st.sampled_from([lo, WEIGHT_MAX]), base)


@st.composite
def arm_params(draw: st.DrawFn) -> ArmParams:
    lengths = tuple(draw(log_range(*LENGTH_RANGE)) for _ in range(3))
    masses = tuple(draw(log_range(*MASS_RANGE)) for _ in range(3))
    g = draw(st.one_of(st.sampled_from(list(G_RANGE)), st.floats(*G_RANGE)))
    dt = draw(log_range(*DT_RANGE))
    n = draw(st.integers(1, 8))
    return ArmParams(lengths=lengths, masses=masses, g=g, dt=dt, horizon=n * dt,
                     inertia=draw(st.sampled_from(["physical", "thesis"])))


def _gripper(params: ArmParams, x: np.ndarray) -> np.ndarray:
    return dynamics.gripper_position(params, np.asarray(x, dtype=np.float64))


@st.composite
def env_setup(draw: st.DrawFn) -> tuple[ArmParams, Task, dict]:
    """Accepted arm, task and env arguments, drawn across their ranges."""
    params = draw(arm_params())
    limit = draw(log_range(1e-3, DIVERGENCE_LIMIT_MAX))
    bound = min(limit, STATE_BOUND)
    x_start = np.array([draw(signed(bound)) for _ in range(9)])
    name = draw(st.sampled_from(TASK_NAMES))
    kw: dict = {"x_start": x_start, "w2": draw(weight(positive=True)),
                "w_final": draw(weight()), "w_twist": draw(weight()),
                "success_radius": draw(log_range(1e-9, SUCCESS_RADIUS_MAX))}
    if name == "reach_state":
        kw["target_state"] = [draw(signed(STATE_BOUND)) for _ in range(9)]
    else:
        # a reachable target: the gripper of some configuration (shrunk a hair towards the
        # middle of the annulus, so that rounding cannot put it outside)
        angles = np.array([draw(st.floats(-4.0, 4.0)) for _ in range(3)])
        point = _gripper(params, np.concatenate([angles, np.zeros(6)]))
        kw["target"] = tuple(float(v) * (1 - 1e-9) for v in point)
    if name == "reach_speed":
        kw["target_velocity"] = (draw(signed(VELOCITY_BOUND)), draw(signed(VELOCITY_BOUND)))
    if name in ("obstacle", "obstacle_less"):
        kw["w1"] = draw(weight())
        kw["obstacle_delta"] = draw(log_range(*DELTA_RANGE))
        centre = np.array([draw(signed(OBSTACLE_BOUND)), draw(signed(OBSTACLE_BOUND))])
        clear = min(np.hypot(*(centre - np.asarray(kw["target"]))),
                    np.hypot(*(centre - _gripper(params, x_start))))
        r = min(draw(log_range(1e-6, OBSTACLE_BOUND)), 0.99 * clear)
        hypothesis.assume(r > 0)
        kw["obstacle"] = (float(centre[0]), float(centre[1]), float(r))
    task = make_task(name, params, **kw)
    env_kw = {"action_bound": draw(log_range(1e-12, ACTION_BOUND_MAX)),
              "divergence_limit": limit,
              "divergence_penalty": draw(st.one_of(st.sampled_from([0.0, DIVERGENCE_PENALTY_MAX]),
                                                   log_range(1e-6, DIVERGENCE_PENALTY_MAX))),
              "observation": draw(st.sampled_from(["state", "goal"]))}
    return params, task, env_kw


ACTION_PATTERNS = st.lists(st.tuples(*[st.sampled_from([-1.0, 0.0, 1.0, 0.37])] * 3),
                           min_size=8, max_size=8)


def _finite_info(info: dict) -> None:
    for key in ("cost_running", "cost_effort", "cost_terminal", "distance", "time"):
        assert np.all(np.isfinite(info[key])), (key, info[key])
    assert np.all(np.isfinite(info["gripper"]))
    for key in ("cost_running", "cost_effort", "cost_terminal"):
        assert np.all(np.asarray(info[key]) >= 0.0), (key, info[key])


@PROPS
@given(env_setup(), ACTION_PATTERNS)
def test_env_rewards_and_observations_finite(setup, pattern) -> None:
    params, task, env_kw = setup
    env = ArmHoldingRodEnv(task=task, params=params, **env_kw)
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)
    total = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow warning is a failure too
        for k in range(env.n_steps):
            action = np.asarray(pattern[k % len(pattern)]) * env.action_bound
            obs, reward, terminated, truncated, info = env.step(action)
            assert np.isfinite(reward) and np.all(np.isfinite(obs)), (reward, obs)
            assert env.observation_space.contains(obs)
            _finite_info(info)
            total += reward
            if terminated:
                break
    assert terminated and np.isfinite(total)


@PROPS
@given(env_setup(), ACTION_PATTERNS)
def test_vector_env_rewards_and_observations_finite(setup, pattern) -> None:
    params, task, env_kw = setup
    vec = ArmHoldingRodVectorEnv(num_envs=2, task=task, params=params, **env_kw)
    obs, info = vec.reset(seed=0)
    assert np.all(np.isfinite(obs))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in range(params.n_steps + 1):  # one step past the end: an autoreset
            a = np.asarray(pattern[k % len(pattern)]) * vec.action_bound
            obs, rewards, terminated, truncated, info = vec.step(np.stack([a, -a]))
            assert np.all(np.isfinite(rewards)) and np.all(np.isfinite(obs))
            assert vec.observation_space.contains(obs)
            _finite_info(info)


@PROPS
@given(env_setup(), st.lists(st.sampled_from([-1.0, 1.0]), min_size=9, max_size=9))
def test_costs_finite_at_the_worst_accepted_state(setup, signs) -> None:
    """The cost (3.5), its gradient and Hessian (the solver's expansion (4.3)) at a state with
    every entry at the largest admissible magnitude, the divergence limit's maximum."""
    params, task, _ = setup
    x = np.asarray(signs) * STATE_BOUND
    u = np.asarray(signs[:3]) * ACTION_BOUND_MAX
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for gn in (False, True):
            for parts in (task.running_derivatives(params, x, gauss_newton=gn, scale=params.dt),
                          task.terminal_derivatives(params, x, gauss_newton=gn)):
                for arr in parts:
                    assert np.all(np.isfinite(arr))
        assert np.isfinite(task.effort_cost(u) * params.dt)
        X = np.stack([x, -x])
        assert np.isfinite(task.total_cost(params, X, u[None]))


def ilqr_config() -> st.SearchStrategy[ILQRConfig]:
    @st.composite
    def build(draw: st.DrawFn) -> ILQRConfig:
        mu = draw(log_range(1e-20, 1e10))
        mu_max = draw(log_range(min(1e20, mu * 10), 1e20))
        return ILQRConfig(
            mu=mu, mu_max=mu_max, mu_growth=draw(log_range(1.01, 1e6)),
            gamma=draw(st.one_of(st.sampled_from([1e-300, 0.99]), st.floats(1e-3, 0.99))),
            eta_min=draw(log_range(1e-20, 1.0)),
            xi1=draw(st.floats(1e-9, 0.999)), xi2=draw(log_range(1.0, 1e12)),
            eps=draw(log_range(1e-12, 1e12)), expected_tol=draw(log_range(1e-16, 1.0)),
            max_iter=draw(st.integers(0, 3)), second_order=draw(st.booleans()),
            hessian=draw(st.sampled_from(["exact", "gauss_newton"])),
            regularization=draw(st.sampled_from(["control", "state"])),
            stop=draw(st.sampled_from(["expected", "thesis"])), parallel=False)
    return build()


@settings(max_examples=30, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(env_setup(), ilqr_config())
def test_solver_ends_with_a_finite_cost_or_a_clear_error(setup, config) -> None:
    params, task, _ = setup
    try:
        with np.errstate(all="ignore"):
            sol = solve(task, params, config=config)
    except ValueError as exc:  # zero control already leaves |x| < 1e8: said so
        assert "diverge" in str(exc)
        return
    assert np.isfinite(sol.cost) and all(np.isfinite(v) for v in sol.cost_terms.values())
    assert np.all(np.isfinite(sol.controls)) and np.all(np.isfinite(sol.states))
    assert sol.iterations <= config.max_iter
    assert sol.stop_reason in {"max_iter", "thesis_eps", "expected_decrease", "cost_change",
                               "regularization", "line_search", "non_finite"}
    assert all(np.isfinite(c) for c in sol.cost_history)
