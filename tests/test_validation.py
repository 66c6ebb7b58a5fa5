"""Argument checks (issue 11): every config field is checked for type, finiteness and range,
every loop of the solver is bounded, a failed reset leaves the env needing a reset.

The property tests over the whole accepted ranges are in ``test_validation_props.py``.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401  (registers the env)
from arm_env.baselines import ilqr
from arm_env.baselines.expert import initial_guesses, solve_expert, solve_experts
from arm_env.baselines.ilqr import ILQRConfig, solve
from arm_env.baselines.policy import ILQRPolicy
from arm_env.costs import W_POINT, W_STATE
from arm_env.env import ArmHoldingRodEnv
from arm_env.params import ArmParams
from arm_env.tasks import make_task
from arm_env.validation import (
    ArgumentTypeError,
    check_bool,
    check_choice,
    check_real,
    check_vector,
    real_array,
)
from arm_env.vector_env import ArmHoldingRodVectorEnv

ENV_ID = "ArmHoldingRod-v0"
SHORT = ArmParams(dt=1e-2)  # N = 100
TINY = {"dt": 1e-2, "horizon": 0.05}  # N = 5


# --------------------------------------------------------------------------- validators
@pytest.mark.parametrize("value", [True, np.bool_(False), "5", b"5", None, [1.0], (1.0,),
                                   np.ones(2), 1 + 2j])
def test_check_real_refuses_non_numbers(value) -> None:
    with pytest.raises(ArgumentTypeError, match="x must be a real number"):
        check_real(value, "x")


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf"), np.float32("nan")])
def test_check_real_refuses_non_finite(value) -> None:
    with pytest.raises(ValueError, match=r"x must be finite and >= 0 and <= 1, got"):
        check_real(value, "x", 0.0, 1.0)


def test_check_real_ranges_and_accepted_types() -> None:
    assert check_real(np.float32(0.5), "x", 0.0, 1.0) == 0.5
    assert type(check_real(np.int64(3), "x", 0.0, 10.0)) is float
    assert check_real(np.array(2.0), "x") == 2.0
    with pytest.raises(ValueError, match=r"x must be finite and > 0 and <= 1, got 0.0"):
        check_real(0.0, "x", 0.0, 1.0, lo_open=True)
    with pytest.raises(ValueError, match="< 1"):
        check_real(1.0, "x", 0.0, 1.0, hi_open=True)


@pytest.mark.parametrize("value", [2.7, 2.0, True, "5", np.float64(3.0), None])
def test_check_real_integer_refuses_floats_bools_and_strings(value) -> None:
    with pytest.raises(ArgumentTypeError, match="n must be an integer"):
        check_real(value, "n", 0, 10, integer=True)


def test_check_real_integer_accepts_numpy_integers() -> None:
    out = check_real(np.int32(7), "n", 0, 10, integer=True)
    assert out == 7 and type(out) is int
    with pytest.raises(ValueError, match=r"n must be an integer >= 0 and <= 10, got 11"):
        check_real(11, "n", 0, 10, integer=True)


def test_check_bool_and_choice() -> None:
    assert check_bool(np.bool_(True), "flag") is True
    for bad in ("no", 1, 0, None, "False"):
        with pytest.raises(ArgumentTypeError, match="flag must be True or False"):
            check_bool(bad, "flag")
    assert check_choice("a", "thing", ("a", "b")) == "a"
    for bad in ("c", 1, None, np.array(["a"])):
        with pytest.raises(ValueError, match=r"unknown thing .*choose one of \['a', 'b'\]"):
            check_choice(bad, "thing", ("a", "b"))


def test_check_vector_and_real_array() -> None:
    assert check_vector(np.arange(3), "v", 3, 5.0) == (0.0, 1.0, 2.0)
    with pytest.raises(ValueError, match="v must have 3 values"):
        check_vector([1.0, 2.0], "v", 3)
    with pytest.raises(ValueError, match="v must be finite"):
        check_vector([1.0, np.nan, 2.0], "v", 3)
    with pytest.raises(ValueError, match=r"v\[1\] = 7 is out of range.*\|v\[i\]\| <= 5"):
        check_vector([1.0, 7.0, 2.0], "v", 3, 5.0)
    for bad in (["1", "2", "3"], [True, 0.5, 1.0], [[1.0, True]], None, "abc", [1.0, [2.0]],
                np.array([1, 2], dtype=complex), np.array([None, 1.0])):
        with pytest.raises(ArgumentTypeError):
            real_array(bad, "v")
    np.testing.assert_array_equal(real_array(np.array([1.0, 2.0], dtype=object), "v"), [1, 2])


# --------------------------------------------------------------------------- ILQRConfig
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"mu_growth": float("nan")}, r"mu_growth must be finite and >= 1.01 and <= 1e\+06, got nan"),
    ({"mu_growth": 1.001}, "mu_growth"),
    ({"mu": float("inf")}, "mu must be finite"),
    ({"mu": 1e-8, "mu_max": 1e-8}, "mu_max must be > mu"),
    ({"mu_max": float("nan")}, "mu_max"),
    ({"gamma": float("nan")}, "gamma"),
    ({"gamma": 0.999}, "gamma"),
    ({"eta_min": 1e-30}, "eta_min"),
    ({"eta_min": 2.0}, "eta_min"),
    ({"xi1": float("nan")}, "xi1"),
    ({"xi2": float("inf")}, "xi2"),
    ({"eps": float("nan")}, "eps"),
    ({"expected_tol": 2.0}, "expected_tol"),
    ({"max_iter": 2_000_000}, "max_iter"),
    ({"threads": 100_000}, "threads"),
])
def test_config_values_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ILQRConfig(**kwargs)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"max_iter": "5"}, "max_iter must be an integer"),
    ({"max_iter": 5.0}, "max_iter must be an integer"),
    ({"max_iter": True}, "max_iter must be an integer"),
    ({"threads": 2.7}, "threads must be an integer"),
    ({"mu": "1e-8"}, "mu must be a real number"),
    ({"gamma": True}, "gamma must be a real number"),
    ({"second_order": "yes"}, "second_order must be True or False"),
    ({"parallel": 1}, "parallel must be True or False"),
    ({"keep_history": None}, "keep_history must be True or False"),
    ({"stop": 1}, "unknown stop rule"),
    ({"backend": None}, "unknown backend"),
])
def test_config_types_refused_not_coerced(kwargs: dict, match: str) -> None:
    with pytest.raises(ArgumentTypeError if "unknown" not in match else ValueError, match=match):
        ILQRConfig(**kwargs)


def test_config_accepts_numpy_scalars_and_keeps_equality() -> None:
    cfg = ILQRConfig(max_iter=np.int64(7), threads=np.int32(2), mu=np.float32(1e-6),
                     second_order=np.bool_(False))
    assert type(cfg.max_iter) is int and type(cfg.threads) is int and type(cfg.mu) is float
    assert cfg == ILQRConfig(max_iter=7, threads=2, mu=float(np.float32(1e-6)),
                             second_order=False)
    assert hash(cfg) == hash(dataclasses.replace(cfg))
    assert ILQRConfig(max_iter=0).max_iter == 0  # no iteration: the initial trajectory


def test_loop_caps_cover_every_accepted_config() -> None:
    default = ILQRConfig()
    assert (default.max_backward_passes, default.max_line_search_steps) == (64, 28)
    worst = ILQRConfig(mu=1e-20, mu_max=1e20, mu_growth=1.01, gamma=0.99, eta_min=1e-20)
    assert worst.max_backward_passes <= ilqr.MAX_BACKWARD_PASSES
    assert worst.max_line_search_steps <= ilqr.MAX_LINE_SEARCH_STEPS
    # eta = 1, gamma, ..., gamma^k >= eta_min: k + 1 steps, within the cap
    for cfg in (default, worst, ILQRConfig(gamma=0.5, eta_min=0.5 ** 26)):
        k, eta = 0, 1.0
        while eta * cfg.gamma >= cfg.eta_min:
            eta *= cfg.gamma
            k += 1
        assert k + 1 <= cfg.max_line_search_steps
    tampered = ILQRConfig()
    object.__setattr__(tampered, "mu_growth", float("nan"))
    object.__setattr__(tampered, "gamma", float("nan"))
    assert tampered.max_backward_passes == ilqr.MAX_BACKWARD_PASSES
    assert tampered.max_line_search_steps == ilqr.MAX_LINE_SEARCH_STEPS


_HANG_SCRIPT = textwrap.dedent("""
    import math
    from arm_env.baselines import ilqr
    from arm_env.baselines.ilqr import ILQRConfig, solve
    from arm_env.params import ArmParams
    from arm_env.tasks import make_task

    try:
        ILQRConfig(mu_growth=float("nan"), max_iter=5)
    except ValueError as exc:
        print("refused:", exc)
    else:
        raise SystemExit("ILQRConfig(mu_growth=nan) was accepted")
    # bypass the check (as a config altered after construction would): the first backward
    # pass fails, mu becomes NaN, and every later pass fails; before the fix this never ended
    cfg = ILQRConfig(max_iter=5, second_order=False)
    object.__setattr__(cfg, "mu_growth", float("nan"))
    calls = [0]
    original = ilqr._Passes.backward

    def backward(self, X, U, mu, second_order):
        calls[0] += 1
        res = original(self, X, U, mu, second_order)
        return (res[0], res[1], 0, res[3], res[4]) if calls[0] == 1 else res

    ilqr._Passes.backward = backward
    params = ArmParams(dt=1e-2)
    sol = solve(make_task("reach_point", params), params, config=cfg)
    print("stop_reason:", sol.stop_reason, "backward passes:", calls[0])
""")


def test_previously_hanging_config_ends_quickly() -> None:
    """Run in a subprocess with a timeout: a regression hangs, it must not hang the suite."""
    out = subprocess.run([sys.executable, "-c", _HANG_SCRIPT], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "refused: mu_growth must be finite" in out.stdout
    assert "stop_reason: regularization" in out.stdout
    passes = int(out.stdout.split("backward passes:")[1])
    assert passes <= ilqr.MAX_BACKWARD_PASSES + 2


class _Counting:
    """Wraps ``_Passes`` methods to count calls and optionally alter their results."""

    def __init__(self, monkeypatch, backward=None, forward=None) -> None:
        self.backward_calls = 0
        self.forward_calls = 0
        orig_b, orig_f = ilqr._Passes.backward, ilqr._Passes.forward
        outer = self

        def b(self, *args):
            outer.backward_calls += 1
            res = orig_b(self, *args)
            return backward(res) if backward else res

        def f(self, *args):
            outer.forward_calls += 1
            res = orig_f(self, *args)
            return forward(res, args) if forward else res

        monkeypatch.setattr(ilqr._Passes, "backward", b)
        monkeypatch.setattr(ilqr._Passes, "forward", f)


def test_regularization_loop_is_bounded(monkeypatch) -> None:
    """A backward pass that always fails raises mu to mu_max within the cap, then stops."""
    cfg = ILQRConfig(max_iter=50, mu_growth=1.01, second_order=True)
    counter = _Counting(monkeypatch, backward=lambda r: (r[0], r[1], 3, r[3], r[4]))
    sol = solve(make_task("reach_point", SHORT), SHORT, config=cfg)
    assert sol.stop_reason == "regularization" and sol.iterations == 0
    assert 2 < counter.backward_calls <= cfg.max_backward_passes


def test_nan_expected_decrease_stops_with_a_reason(monkeypatch) -> None:
    _Counting(monkeypatch, backward=lambda r: (r[0], r[1], r[2], float("nan"), r[4]))
    sol = solve(make_task("reach_point", SHORT), SHORT, config=ILQRConfig(max_iter=20))
    assert sol.stop_reason == "non_finite" and sol.iterations == 0
    assert np.isfinite(sol.cost)


def test_line_search_is_bounded(monkeypatch) -> None:
    """A forward pass that always diverges fails every line search within its cap."""
    cfg = ILQRConfig(max_iter=3, gamma=0.9, eta_min=1e-6)
    counter = _Counting(monkeypatch,
                        forward=lambda r, args: r if args[-1] == 0.0 else (r[0], r[1], np.inf))
    sol = solve(make_task("reach_point", SHORT), SHORT, config=cfg)
    assert sol.iterations == 0 and sol.stop_reason in {"max_iter", "line_search"}
    # one initial rollout, then at most max_iter line searches of at most the cap each
    assert counter.forward_calls - 1 <= cfg.max_iter * cfg.max_line_search_steps
    assert counter.forward_calls - 1 >= cfg.max_iter * 100  # gamma^k >= 1e-6: 132 steps


def test_solver_arguments_checked() -> None:
    task = make_task("reach_point", SHORT)
    with pytest.raises(ArgumentTypeError, match="config must be an ILQRConfig"):
        solve(task, SHORT, config={"max_iter": 3})  # type: ignore[arg-type]
    with pytest.raises(ArgumentTypeError, match="params must be"):
        solve(task, "short")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="initial_controls must be an array of real"):
        solve(task, SHORT, initial_controls=[["0", "0", "0"]] * SHORT.n_steps)


def test_expert_arguments_checked() -> None:
    task = make_task("reach_point", SHORT)
    with pytest.raises(ArgumentTypeError, match="starts must be a sequence of names"):
        solve_expert(task, SHORT, starts="zeros")
    with pytest.raises(ValueError, match="unknown start 'zero'"):
        initial_guesses(task, SHORT, starts=("zero",))
    with pytest.raises(ValueError, match="methods must name at least one"):
        solve_experts([task], SHORT, methods=())
    with pytest.raises(ValueError, match="unknown method"):
        solve_expert(task, SHORT, methods=("newton",))
    with pytest.raises(ArgumentTypeError, match="search_max_iter must be an integer"):
        solve_experts([task], SHORT, search_max_iter=2.5)
    with pytest.raises(ArgumentTypeError, match="polish must be True or False"):
        solve_expert(task, SHORT, polish="yes")
    with pytest.raises(ArgumentTypeError, match="cache must be True or False"):
        solve_expert(task, SHORT, cache=None)
    with pytest.raises(TypeError, match="Task"):
        solve_expert("reach_point", SHORT)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- ArmParams
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"lengths": (0.7, 0.7, True)}, "lengths must be an array of real numbers"),
    ({"lengths": "abc"}, "lengths must be 3 real numbers"),
    ({"lengths": (0.7, 0.7, 1e3)}, r"lengths must be finite and positive, each in "
                                   r"\[0.001, 100\] m"),
    ({"masses": (0.8, 0.8, 1e-9)}, "masses must be finite and positive"),
    ({"g": 1e3}, r"g must be finite and in \[0, 100\]"),
    ({"g": True}, "g must be a real number"),
    ({"dt": "0.01"}, "dt must be a real number"),
    ({"dt": 1e-7, "horizon": 1e-6}, r"dt must be finite and positive, in \[1e-06, 1\] s"),
    ({"horizon": 1e5}, "horizon must be finite and positive, at most 10000 s"),
    ({"dt": 1e-5, "horizon": 20.0}, "at most 1000000 steps"),
    ({"inertia": 4.0}, "unknown inertia convention"),
])
def test_params_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ArmParams(**kwargs)


def test_params_accept_numpy_values() -> None:
    p = ArmParams(lengths=np.array([0.7, 0.7, 1.6]), masses=[1, 1, 1], g=np.float32(9.0),
                  dt=np.float64(0.01))
    assert p.lengths == (0.7, 0.7, 1.6) and p.masses == (1.0, 1.0, 1.0)
    assert p.n_steps == 100 and ArmParams(dt=1e-6).n_steps == 1_000_000


# --------------------------------------------------------------------------- tasks
def test_task_replace_revalidates() -> None:
    task = make_task("reach_point")
    with pytest.raises(ValueError, match="w_final must be finite and >= 0"):
        task.replace(w_final=float("nan"))
    with pytest.raises(ValueError, match="w2 must be finite and > 0"):
        task.replace(w2=-1.0)
    with pytest.raises(ValueError, match="w_final must be finite.*<= 1e\\+12"):
        task.replace(w_final=1e308)
    with pytest.raises(ArgumentTypeError, match="w1 must be a real number"):
        task.replace(w1="0.1")
    with pytest.raises(ValueError, match=r"x_start\[0\] = 1e\+160 is out of range"):
        task.replace(x_start=(1e160,) * 9)
    with pytest.raises(ValueError, match="success_radius"):
        task.replace(success_radius=0.0)
    with pytest.raises(ValueError, match="unknown preset"):
        task.replace(preset="custom")
    with pytest.raises(ArgumentTypeError, match="Task.terminal must be a CostTerm"):
        task.replace(terminal=None)


def test_task_replace_recomputes_the_cost_vectors() -> None:
    task = make_task("reach_point")
    x = np.zeros(9)
    assert task.terminal_spec[W_POINT] == 1000.0
    heavier = task.replace(w_final=5000.0)
    assert heavier.terminal_spec[W_POINT] == 5000.0
    assert heavier.terminal_cost(SHORT, x) == pytest.approx(5 * task.terminal_cost(SHORT, x))
    moved = task.replace(x_start=(-1.0,) * 3 + (0.0,) * 6)
    assert moved.x_start == (-1.0,) * 3 + (0.0,) * 6 and moved.w_final == task.w_final
    np.testing.assert_array_equal(moved.terminal_spec, task.terminal_spec)


@pytest.mark.parametrize(("args", "kwargs", "match"), [
    (("reach_state",), {"target_state": [1e160] * 9}, r"target_state\[0\] = 1e\+160"),
    (("reach_state",), {"target_state": [1.0] * 8 + [True]}, "target_state must be an array"),
    (("reach_point",), {"w_final": 1e308}, "w_final must be finite"),
    (("reach_point",), {"w2": True}, "w2 must be a real number"),
    (("reach_point",), {"target": (1e160, 0.0)}, "unreachable target"),
    (("reach_speed",), {"target_velocity": (1e160, 0.0)}, r"target_velocity\[0\]"),
    (("obstacle",), {"obstacle": (1e160, 0.0, 0.3)}, r"obstacle\[0\] = 1e\+160"),
    (("obstacle",), {"obstacle": (3.0, 3.0, 1e5)}, r"obstacle\[2\]"),
    (("obstacle",), {"obstacle_delta": 1e-12}, "obstacle_delta must be finite"),
    (("obstacle",), {"success_radius": float("inf")}, "success_radius must be finite"),
    (("reach_point",), {"preset": 1}, "unknown preset"),
    (("reach_point", "params"), {}, "params must be an arm_env.params.ArmParams"),
])
def test_make_task_refuses_values_that_could_overflow(args, kwargs, match) -> None:
    with pytest.raises(ValueError, match=match):
        make_task(*args, **kwargs)


def test_stacked_cost_terms_checked() -> None:
    from arm_env.costs import GripperPointError

    task = make_task("reach_point")
    task.replace(terminal=GripperPointError(np.array([[1.6, 1.2], [1.0, 2.0]])))
    with pytest.raises(ValueError, match="Task.terminal: the gripper target must be finite"):
        task.replace(terminal=GripperPointError(np.array([[1.6, 1.2], [np.nan, 2.0]])))
    with pytest.raises(ValueError, match="state target"):
        make_task("reach_state").replace(terminal=dataclasses.replace(
            make_task("reach_state").terminal, target=(1e200,) * 9))
    assert make_task("reach_state").terminal_spec[W_STATE] == 1e4


# --------------------------------------------------------------------------- environment
@pytest.mark.parametrize(("kwargs", "match"), [
    ({"random_task": "no"}, "random_task must be True or False"),
    ({"random_task": 1}, "random_task must be True or False"),
    ({"action_bound": True}, "action_bound must be a real number"),
    ({"action_bound": "5"}, "action_bound must be a real number"),
    ({"action_bound": 1e200}, r"action_bound must be finite and > 0 and <= 1e\+09"),
    ({"action_bound": float("nan")}, "action_bound must be finite"),
    ({"divergence_limit": 1e200}, "divergence_limit must be finite"),
    ({"divergence_limit": 0.0}, "divergence_limit must be finite and > 0"),
    ({"divergence_penalty": 1e300}, "divergence_penalty must be finite"),
    ({"divergence_penalty": -1.0}, "divergence_penalty must be finite and >= 0"),
    ({"observation": 5}, "unknown observation mode"),
    ({"preset": "paper"}, "unknown preset"),
    ({"task": 5}, "unknown task"),
    ({"params": {"dt": 0.01}}, "params must be an arm_env.params.ArmParams"),
    ({"horizon": "1"}, "horizon must be a real number"),
    ({"dt": True}, "dt must be a real number"),
    ({"task": "reach_state", "target_state": [1e160] * 9}, r"target_state\[0\]"),
    ({"w_final": 1e308}, "w_final must be finite"),
    ({"x_start": [0.0] * 8 + ["1"]}, "x_start must be an array of real numbers"),
])
def test_env_kwargs_refused(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        gym.make(ENV_ID, **kwargs)
    with pytest.raises(ValueError, match=match):
        ArmHoldingRodVectorEnv(num_envs=2, **kwargs)


def test_vector_env_own_arguments_refused() -> None:
    for bad in (0, 2.0, True, "2"):
        with pytest.raises(ValueError, match="num_envs must be an integer"):
            ArmHoldingRodVectorEnv(num_envs=bad)
    with pytest.raises(ArgumentTypeError, match="parallel must be True or False"):
        ArmHoldingRodVectorEnv(num_envs=2, parallel="yes")
    with pytest.raises(ValueError, match="unknown autoreset_mode"):
        ArmHoldingRodVectorEnv(num_envs=2, autoreset_mode="sometimes")


def test_goal_observation_space_holds_every_goal() -> None:
    env = ArmHoldingRodEnv(task="obstacle", observation="goal", divergence_limit=10.0,
                           obstacle=(-50.0, 50.0, 5.0))
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


X_IN = np.array([-1.0, -1.2, -1.3, 0, 0, 0, 0, 0, 0], dtype=float)


def _obstacle_around(x: np.ndarray) -> tuple[float, float, float]:
    """An obstacle of radius 0.3 m centred on the gripper of ``x`` (the default start's
    gripper (0.51, -2.96) and the default target lie outside it)."""
    from arm_env.dynamics import gripper_position

    g = gripper_position(ArmParams(), x)
    return (float(g[0]), float(g[1]), 0.3)


def test_reset_x_start_goes_through_the_constructor_checks() -> None:
    x, obstacle = X_IN, _obstacle_around(X_IN)
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle") as at_make:
        gym.make(ENV_ID, task="obstacle", obstacle=obstacle, x_start=x)
    env = gym.make(ENV_ID, task="obstacle", obstacle=obstacle)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle") as at_reset:
        env.reset(options={"x_start": x})
    assert str(at_reset.value) == str(at_make.value)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(3))
    # a given Task whose start lies in its obstacle is refused too
    task = make_task("obstacle", obstacle=obstacle)
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle"):
        env.reset(options={"task": task.replace(x_start=tuple(x))})
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle"):
        env.reset(options={"task": task, "x_start": x})
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle"):
        ArmHoldingRodEnv(task=task.replace(x_start=tuple(x)))
    vec = ArmHoldingRodVectorEnv(num_envs=2, task="obstacle", obstacle=obstacle)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle"):
        vec.reset(options={"x_start": np.stack([np.asarray(task.x_start), x])})
    # the reset changed no sub-environment, and the vector env needs a reset now
    assert all(t.x_start == task.x_start for t in vec.tasks)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 3)))
    vec.reset(seed=0)
    vec.step(np.zeros((2, 3)))


@pytest.mark.parametrize("bad_options", [
    {"x_start": [1e9] * 9},
    {"x_start": [np.nan] * 9},
    {"target": (0.0, 9.0)},
    {"tragte": (0.0, 1.0)},
    {"task": "fly"},
    {"w2": -1.0},
])
def test_failed_first_reset_through_gym_make(bad_options: dict) -> None:
    """gym.make's PassiveEnvChecker marks its first reset checked before calling it; after a
    first reset that raised, the next valid reset and step must work (they failed inside the
    checker with a TypeError)."""
    env = gym.make(ENV_ID, **TINY)
    with pytest.raises(ValueError):
        env.reset(seed=0, options=bad_options)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(np.zeros(3))
    obs, _ = env.reset(seed=0)
    obs2, reward, terminated, truncated, info = env.step(np.zeros(3))
    assert np.all(np.isfinite(obs2)) and np.isfinite(reward)
    assert info["step"] == 1


def test_failed_reset_mid_episode_needs_a_reset() -> None:
    for env in (gym.make(ENV_ID, **TINY), ArmHoldingRodEnv(**TINY)):
        obs0, _ = env.reset(seed=0)
        env.step(np.zeros(3))
        task = env.unwrapped.task
        with pytest.raises(ValueError, match="x_start"):
            env.reset(options={"x_start": [1e9] * 9})
        assert env.unwrapped.task is task  # the failed reset set no new task
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(np.zeros(3))  # the old episode cannot be continued
        with pytest.raises(gym.error.Error, match="Seed"):
            env.reset(seed="zero")  # a bad seed fails the same way
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(np.zeros(3))
        obs, _ = env.reset(seed=0)
        np.testing.assert_array_equal(obs, obs0)
        for _ in range(5):
            *_, terminated, _, info = env.step(np.zeros(3))
        assert terminated and info["step"] == 5


def test_passive_checker_still_checks_after_a_failed_first_reset() -> None:
    from gymnasium.wrappers import PassiveEnvChecker

    env = gym.make(ENV_ID, **TINY)
    checker = env
    while not isinstance(checker, PassiveEnvChecker):
        checker = checker.env
    with pytest.raises(ValueError):
        env.reset(options={"x_start": [1e9] * 9})
    assert checker.checked_reset is False  # re-armed: the next reset is checked
    env.reset(seed=0)
    assert checker.checked_reset is True and checker._previous_data is not None
    env.step(np.zeros(3))
    assert checker.checked_step is True


# --------------------------------------------------------------------------- policy
@pytest.fixture(scope="module")
def policy_env():
    env = gym.make(ENV_ID, task="reach_point", dt=1e-2)
    policy = ILQRPolicy(env, search="single")
    obs, _ = env.reset(seed=0)
    policy.predict(obs)
    return env, policy, obs


@pytest.mark.parametrize(("observation", "match"), [
    (None, r"observation must have shape \(9\+,\) or \(1, 9\+\) for 1 env\(s\), got None"),
    (np.full(9, np.nan), r"observation must be finite \(shape \(9\+,\)"),
    (np.array([0.0] * 8 + [np.inf]), "observation must be finite"),
    (np.zeros(4), r"observation must have shape \(9\+,\).*got \(4,\)"),
    (np.zeros((2, 9)), r"observation must have shape.*got \(2, 9\)"),
    (np.zeros((1, 1, 9)), r"observation must have shape.*got \(1, 1, 9\)"),
    (np.float64(1.0), r"observation must have shape.*got \(\)"),
    (["a"] * 9, r"observation must be a real-valued array of shape \(9\+,\)"),
    ([[0.0] * 9, [0.0]], "observation must have shape"),
    (np.array([True] * 9), "real-valued"),
])
def test_predict_refuses_bad_observations(policy_env, observation, match: str) -> None:
    _, policy, _ = policy_env
    with pytest.raises(ValueError, match=match):
        policy.predict(observation)


def test_predict_accepts_valid_observations(policy_env) -> None:
    _, policy, obs = policy_env
    a, _ = policy.predict(obs)
    b, _ = policy.predict(obs[None])
    c, _ = policy.predict(obs.astype(np.float32).astype(np.float64).tolist())
    np.testing.assert_array_equal(a, b[0])
    assert a.shape == (3,) and np.all(np.isfinite(a)) and c.shape == (3,)
    with pytest.raises(ValueError, match="episode_start must be 1 bool"):
        policy.predict(obs, episode_start=np.array([True, False]))


def test_policy_arguments_refused(policy_env) -> None:
    env, _, _ = policy_env
    for bad in (2.7, True, "5", 0):
        with pytest.raises(ValueError, match="replan_every must be an integer"):
            ILQRPolicy(env, mode="receding", replan_every=bad)
    with pytest.raises(ValueError, match="unknown search"):
        ILQRPolicy(env, search=1)
    with pytest.raises(ArgumentTypeError, match="config must be an ILQRConfig"):
        ILQRPolicy(env, config={"max_iter": 3})
    for bad in ("zeros", (), ("zeros", "random"), None):
        with pytest.raises(ValueError, match="starts must be a non-empty sequence"):
            ILQRPolicy(env, starts=bad)
    assert ILQRPolicy(env, replan_every=np.int64(10)).replan_every == 10
