"""Tests of the task variants (docs/tasks.md): construction, validation, sampling, cost (3.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from arm_env import costs, tasks
from arm_env import placement as placement_mod
from arm_env.dynamics import gripper_position, rollout
from arm_env.params import ArmParams
from arm_env.tasks import TASK_NAMES, make_task, sample_task

PARAMS = ArmParams()
X_START = np.array([-1.4, -1.4, -1.4, 0, 0, 0, 0, 0, 0], dtype=float)


# --------------------------------------------------------------------------- make_task
@pytest.mark.parametrize("name", TASK_NAMES)
@pytest.mark.parametrize("preset", tasks.PRESETS)
def test_make_task_every_name_and_preset(name, preset):
    task = make_task(name, preset=preset)
    assert task.name == name and task.preset == preset
    np.testing.assert_array_equal(task.x_start, X_START)
    assert task.w2 == 1e-2
    assert task.w_final == (1.0 if preset == "thesis" else tasks.DEFAULT_WEIGHTS[name]["w_final"])
    assert len(task.goal()) == tasks.GOAL_DIM
    if name == "reach_state":
        assert isinstance(task.terminal, costs.StateError)
        assert task.running is None and task.w1 == 0.0 and task.w_twist == 0.0
        xf = np.array([-0.5, 1.1, 1.4, -5, -5, -5, 0, 0, 0])
        np.testing.assert_array_equal(task.target_state, xf)
        np.testing.assert_allclose(task.target_point, gripper_position(PARAMS, xf), atol=1e-15)
    else:
        assert task.w_twist == 1e-5  # Remark 6
        assert task.target_point == tasks.DEFAULT_TARGET_POINT
    if name == "reach_speed":
        assert isinstance(task.terminal, costs.SumOfTerms)
        assert task.target_velocity == tasks.DEFAULT_TARGET_VELOCITY
    else:
        assert task.target_velocity is None
    if name in ("obstacle", "obstacle_less"):
        assert isinstance(task.running, costs.ObstacleBarrier)
        assert task.obstacle == tasks.DEFAULT_OBSTACLE and task.w1 > 0
    else:
        assert task.obstacle is None and task.running is None and task.w1 == 0.0
    # a rollout's cost is finite and positive
    controls = np.zeros((PARAMS.n_steps, 3))
    J = task.total_cost(PARAMS, rollout(PARAMS, task.x_start, controls), controls)
    assert np.isfinite(J) and J > 0


def test_obstacle_less_has_smaller_barrier_weight():
    assert make_task("obstacle_less").w1 < make_task("obstacle").w1


def test_default_obstacle_leaves_start_and_target_free():
    """Neither the start gripper nor the default target is inside the default obstacle.

    (The default obstacle is not on the straight start -> target segment of the gripper: it
    is ~0.75 m from it. It lies on the unobstructed optimal path instead, see the report.)
    """
    task = make_task("obstacle")
    a = gripper_position(PARAMS, X_START)
    b = np.asarray(task.target_point)
    c, r = np.asarray(task.obstacle[:2]), task.obstacle[2]
    assert np.hypot(*(a - c)) > r + 0.1 and np.hypot(*(b - c)) > r + 0.1
    assert task.running == costs.ObstacleBarrier(tuple(c), r, tasks.OBSTACLE_DELTA)


def test_overrides():
    task = make_task("obstacle", target=(1.0, 1.5), obstacle=(1.5, 0.0, 0.2), w1=0.5, w2=0.1,
                     w_final=7.0, w_twist=0.0, x_start=np.arange(9) * 0.1)
    assert task.target_point == (1.0, 1.5) and task.obstacle == (1.5, 0.0, 0.2)
    assert (task.w1, task.w2, task.w_final, task.w_twist) == (0.5, 0.1, 7.0, 0.0)
    np.testing.assert_allclose(task.x_start, np.arange(9) * 0.1)
    assert task.running == costs.ObstacleBarrier((1.5, 0.0), 0.2, tasks.OBSTACLE_DELTA)


@pytest.mark.parametrize(
    ("args", "kwargs", "match"),
    [
        (("reach_the_moon",), {}, r"unknown task 'reach_the_moon'"),
        (("reach_point",), {"preset": "fast"}, r"unknown preset 'fast'"),
        (("reach_point",), {"target": (5.0, 0.0)}, r"unreachable target"),
        (("reach_point",), {"target": (0.1, 0.0)}, r"unreachable target"),  # inner radius 0.2
        (("reach_speed",), {"target": (0.0, -3.01)}, r"unreachable target"),
        (("reach_point",), {"target": (float("nan"), 1.0)}, r"target must be finite"),
        (("reach_point",), {"target": (1.0, 1.0, 1.0)}, r"target must have 2 values"),
        (("obstacle",), {"target": (1.6, 1.2), "obstacle": (1.5, 1.1, 0.3)},
         r"inside the obstacle"),
        (("obstacle",), {"obstacle": (1.9, -0.6, 0.0)}, r"radius must be > 0"),
        (("obstacle",), {"obstacle": (1.9, float("inf"), 0.3)}, r"obstacle must be finite"),
        (("reach_point",), {"x_start": np.zeros(6)}, r"x_start must have 9 values"),
        (("reach_point",), {"x_start": np.zeros((1, 9))}, r"x_start must have 9 values"),
        (("reach_state",), {"target_state": np.zeros(3)}, r"target_state must have 9 values"),
        (("reach_state",), {"target": (1.0, 1.0)}, r"reach_state takes target_state"),
        (("reach_point",), {"obstacle": (1.0, 1.0, 0.1)}, r"takes no obstacle"),
        (("reach_point",), {"target_velocity": (1.0, 1.0)}, r"takes no target_velocity"),
        (("reach_point",), {"w2": 0.0}, r"w2 must be finite and > 0"),
        (("reach_point",), {"w_final": -1.0}, r"w_final must be finite and >= 0"),
    ],
)
def test_make_task_errors(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_task(*args, **kwargs)


def test_unreachable_message_names_the_annulus():
    with pytest.raises(ValueError, match=r"\[0\.200, 3\.000\] m"):
        make_task("reach_point", target=(3.5, 0.0))
    # the boundary of the annulus is reachable (arm fully stretched)
    make_task("reach_point", target=(3.0, 0.0))


def test_workspace_radii():
    assert tasks.workspace_radii(PARAMS) == pytest.approx((0.2, 3.0))
    assert tasks.workspace_radii(ArmParams(lengths=(1.0, 1.0, 1.0))) == (0.0, 3.0)
    assert tasks.workspace_radii(ArmParams(lengths=(2.0, 0.5, 0.5))) == pytest.approx((1.0, 3.0))


# --------------------------------------------------------------------------- sample_task
@pytest.mark.parametrize("name", TASK_NAMES)
def test_sample_task_deterministic(name):
    a = sample_task(name, np.random.default_rng(123))
    b = sample_task(name, np.random.default_rng(123))
    c = sample_task(name, np.random.default_rng(124))
    assert a == b
    assert a != c
    assert a.x_start != c.x_start


@pytest.mark.parametrize("placement", tasks.OBSTACLE_PLACEMENTS)
@pytest.mark.parametrize("name", TASK_NAMES)
def test_sampled_tasks_are_valid(name, placement):
    from arm_env.placement import approximate_path

    rng = np.random.default_rng(2024)
    inner, outer = tasks.workspace_radii(PARAMS)
    for _ in range(60):
        task = sample_task(name, rng, obstacle_placement=placement)
        xs = np.asarray(task.x_start)
        assert np.all(np.abs(xs[:3] + 1.4) <= 0.2) and np.all(xs[3:] == 0)
        if name == "reach_state":
            xf = np.asarray(task.target_state)
            assert np.all(np.abs(xf[:3] - np.array([-0.5, 1.1, 1.4])) <= 0.3)
            assert np.all(np.abs(xf[3:6] + 5) <= 1) and np.all(xf[6:] == 0)
            continue
        r = math.hypot(*task.target_point)
        assert 1.2 <= r <= 2.7 and inner <= r <= outer
        tasks.check_reachable(PARAMS, task.target_point)
        if name == "reach_speed":
            assert np.hypot(*task.target_velocity) <= 2.0
        if name in ("obstacle", "obstacle_less"):
            start = gripper_position(PARAMS, xs)
            target = np.asarray(task.target_point)
            c, rad = np.asarray(task.obstacle[:2]), task.obstacle[2]
            lo, hi = {"segment": (0.15, 0.3), "close": (0.25, 1 / 3)}.get(placement, (0.2, 0.3))
            assert lo <= rad <= hi + 1e-12
            # neither the start gripper nor the target is inside (documented margin 0.1 m)
            assert np.hypot(*(start - c)) > rad + 0.1
            assert np.hypot(*(target - c)) > rad + 0.1
            assert task.running == costs.ObstacleBarrier(tuple(c), rad, tasks.OBSTACLE_DELTA)
            if placement == "path":  # on the approximate optimal path, u in [0.4, 0.5]
                path = approximate_path(PARAMS, xs, task.target_point, np.linspace(0.4, 0.5, 2001))
                assert np.min(np.hypot(*(path - c).T)) < 1e-3
                continue
            if placement in ("approach", "close"):  # on its last part: u >= 0.4, the edge
                u = np.linspace(0.4, 1.0, 60001)  # 0.15-0.3 m ("close": 0.1-0.175 m) before
                path = approximate_path(PARAMS, xs, task.target_point, u,  # the target
                                        coef=placement_mod.COEFS[placement])
                j = np.argmin(np.hypot(*(path - c).T))
                assert np.hypot(*(path[j] - c)) < 1e-3
                before = (1.0 - u[j]) * np.hypot(*(target - start)) - rad
                lo, hi = (0.15, 0.3) if placement == "approach" else (0.1, 0.175)
                assert u[j] < 0.4 + 1e-4 or lo - 1e-3 <= before <= hi + 1e-3
                continue
            # the centre is on the segment start -> target, at a fraction in [0.35, 0.65]
            d = target - start
            frac = (c - start) @ d / (d @ d)
            cross = d[0] * (c - start)[1] - d[1] * (c - start)[0]
            assert 0.35 <= frac <= 0.65
            assert abs(cross) < 1e-9 * (d @ d)
            assert task.running == costs.ObstacleBarrier(tuple(c), rad, tasks.OBSTACLE_DELTA)


def test_sample_task_overrides_and_errors():
    task = sample_task("reach_point", np.random.default_rng(0), w_final=3.0, preset="thesis")
    assert task.w_final == 3.0 and task.preset == "thesis"
    with pytest.raises(ValueError, match="unknown task"):
        sample_task("nope", np.random.default_rng(0))


# --------------------------------------------------------------------------- the cost (3.5)
@pytest.mark.parametrize("name", TASK_NAMES)
def test_total_cost_is_sum_of_terms(name):
    rng = np.random.default_rng(5)
    params = ArmParams(dt=0.01, horizon=0.5)
    task = make_task(name)
    controls = rng.normal(0, 20, (4, params.n_steps, 3))
    states = rollout(params, task.x_start, controls)
    parts = task.cost_terms(params, states, controls)
    assert set(parts) == {"terminal", "running", "effort"}
    total = task.total_cost(params, states, controls)
    assert total.shape == (4,)
    np.testing.assert_allclose(total, parts["terminal"] + parts["running"] + parts["effort"],
                               rtol=1e-15)
    for b in range(4):
        assert task.total_cost(params, states[b], controls[b]) == pytest.approx(total[b],
                                                                               rel=1e-14)
    assert np.all(parts["effort"] > 0) and np.all(parts["terminal"] > 0)
    if name != "reach_state":
        assert np.all(parts["running"] > 0)


def _gripper(params, x):
    l = params.lengths
    return (sum(l[i] * math.cos(x[i]) for i in range(3)),
            sum(l[i] * math.sin(x[i]) for i in range(3)))


def _gripper_vel(params, x):
    l = params.lengths
    return (-sum(l[i] * x[3 + i] * math.sin(x[i]) for i in range(3)),
            sum(l[i] * x[3 + i] * math.cos(x[i]) for i in range(3)))


def _hand_cost(task, params, states, controls):
    """(3.5) written out with scalar arithmetic, independent of the cost classes."""
    dt, N = params.dt, len(controls)
    xN = states[N]
    if task.name == "reach_state":
        terminal = sum((xN[i] - task.target_state[i]) ** 2 for i in range(9))
    else:
        ex, ey = _gripper(params, xN)
        terminal = (ex - task.target_point[0]) ** 2 + (ey - task.target_point[1]) ** 2
        if task.name == "reach_speed":
            vx, vy = _gripper_vel(params, xN)
            terminal += (vx - task.target_velocity[0]) ** 2 + (vy - task.target_velocity[1]) ** 2
    J = task.w_final * terminal
    for k in range(N):  # k = 1..N in the thesis: states x^1..x^N, controls u^1..u^N
        x, u = states[k], controls[k]
        q = 0.0
        if task.obstacle is not None:
            cx, cy, r = task.obstacle
            ex, ey = _gripper(params, x)
            s = (ex - cx) ** 2 + (ey - cy) ** 2 - r**2
            d0 = tasks.OBSTACLE_DELTA  # s^-2 outside, its Taylor continuation below d0
            q = s**-2 if s >= d0 else d0**-2 - 2 * d0**-3 * (s - d0) + 3 * d0**-4 * (s - d0) ** 2
        twist = x[0] ** 2 + (x[1] - x[0]) ** 2 + (x[2] - x[1]) ** 2
        J += (task.w1 * q + task.w_twist * twist) * dt
        J += task.w2 * (u[0] ** 2 + u[1] ** 2 + u[2] ** 2) * dt
    return J


@pytest.mark.parametrize("name", TASK_NAMES)
def test_cost_equals_hand_written_sum_tiny_horizon(name):
    params = ArmParams(dt=0.1, horizon=0.3)  # N = 3
    assert params.n_steps == 3
    rng = np.random.default_rng(TASK_NAMES.index(name))
    kwargs = {}
    if name in ("obstacle", "obstacle_less"):
        # an obstacle close to the start gripper so that the barrier is not negligible
        e0 = gripper_position(params, X_START)
        kwargs["obstacle"] = (float(e0[0]) + 0.35, float(e0[1]), 0.3)
    task = make_task(name, params, **kwargs)
    controls = rng.normal(0, 30, (3, 3))
    states = rollout(params, task.x_start, controls)
    expected = _hand_cost(task, params, states, controls)
    assert float(task.total_cost(params, states, controls)) == pytest.approx(expected, rel=1e-13)
    # and the running part really counts the barrier where there is one
    if task.obstacle is not None:
        assert task.cost_terms(params, states, controls)["running"] > 0.1 * task.w1


def test_running_and_terminal_derivatives_match_terms():
    rng = np.random.default_rng(9)
    X = np.concatenate([rng.uniform(-3, 3, (5, 3)), rng.normal(0, 2, (5, 6))], axis=-1)
    for name in TASK_NAMES:
        task = make_task(name)
        v, g, H = task.running_derivatives(PARAMS, X)
        tv, tg, tH = costs.TwistPenalty().derivatives(PARAMS, X)
        ev, eg, eH = v * 0, g * 0, H * 0
        if task.running is not None:
            ev, eg, eH = task.running.derivatives(PARAMS, X)
        np.testing.assert_allclose(v, task.w1 * ev + task.w_twist * tv, rtol=1e-14)
        np.testing.assert_allclose(g, task.w1 * eg + task.w_twist * tg, rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(H, task.w1 * eH + task.w_twist * tH, rtol=1e-14, atol=1e-300)
        np.testing.assert_allclose(task.running_cost(PARAMS, X), v, rtol=1e-14)
        v, g, H = task.terminal_derivatives(PARAMS, X)
        rv, rg, rH = task.terminal.derivatives(PARAMS, X)
        np.testing.assert_allclose(v, task.w_final * rv, rtol=1e-14)
        np.testing.assert_allclose(g, task.w_final * rg, rtol=1e-14)
        np.testing.assert_allclose(H, task.w_final * rH, rtol=1e-14)
        np.testing.assert_allclose(task.terminal_cost(PARAMS, X), v, rtol=1e-14)


def test_distance_speed_and_clearance():
    x = np.zeros(9)  # gripper (3, 0)
    x[3:6] = [1.0, 2.0, 3.0]  # gripper velocity (0, 6.9)
    task = make_task("reach_speed", target=(3.0, 0.0), target_velocity=(0.0, 6.0))
    assert task.distance(PARAMS, x) == pytest.approx(0.0, abs=1e-14)
    assert task.speed_error(PARAMS, x) == pytest.approx(0.9, rel=1e-13)
    ob = make_task("obstacle", target=(1.6, 1.2), obstacle=(2.0, 0.0, 0.5))
    assert ob.obstacle_clearance(PARAMS, x) == pytest.approx(0.5, rel=1e-13)
    assert ob.speed_error(PARAMS, x) is None
    assert make_task("reach_point").obstacle_clearance(PARAMS, x) is None
    np.testing.assert_array_equal(ob.goal(), [1.6, 1.2, 0.0, 0.0, 2.0, 0.0, 0.5])


def test_reach_state_goal_identifies_the_target_state() -> None:
    """Two reach_state instances differing only in the target rates (the gripper target is
    the same) have different goals: the goal observation tells them apart."""
    xf = np.array([-0.5, 1.1, 1.4, -5.0, -5.0, -5.0, 0, 0, 0])
    a = make_task("reach_state", target_state=xf)
    b = make_task("reach_state", target_state=xf + np.r_[0, 0, 0, 0.5, -0.5, 0.2, 0, 0, 0])
    assert a.target_point == b.target_point
    np.testing.assert_array_equal(a.goal(), [*xf[:6], 0.0])
    assert not np.array_equal(a.goal(), b.goal()) and len(a.goal()) == tasks.GOAL_DIM


def test_random_targets_scale_with_the_arm() -> None:
    small = ArmParams(lengths=(0.3, 0.3, 0.3))
    rng = np.random.default_rng(0)
    for name in ("reach_point", "reach_speed", "obstacle"):
        for _ in range(20):
            task = sample_task(name, rng, small)
            assert 0.4 * 0.9 - 1e-12 <= np.hypot(*task.target_point) <= 0.9 * 0.9 + 1e-12


def test_obstacle_containing_the_start_gripper_is_rejected() -> None:
    with pytest.raises(ValueError, match="start gripper .* inside the obstacle"):
        make_task("obstacle", obstacle=(0.5, -2.9, 0.3))


# --------------------------------------------------------------------------- the packed cost
@pytest.mark.parametrize("name", TASK_NAMES)
def test_cost_spec_packs_running_with_effort_and_terminal(name):
    """One packed description of (3.5): the running vector carries ``w2`` (``W_EFFORT``), the
    terminal one none; the parts of ``J`` are the kernels' on those two vectors."""
    task = make_task(name, PARAMS, w2=3e-2)
    spec = task.cost_spec
    assert spec.shape == (2, costs.SPEC_SIZE) and not spec.flags.writeable
    np.testing.assert_array_equal(spec[costs.RUNNING], task.running_spec)
    np.testing.assert_array_equal(spec[costs.TERMINAL], task.terminal_spec)
    assert task.running_spec[costs.W_EFFORT] == 3e-2 and task.terminal_spec[costs.W_EFFORT] == 0
    u = np.random.default_rng(0).normal(0, 10, (5, 3))
    np.testing.assert_array_equal(task.effort_cost(u), 3e-2 * (u * u).sum(-1))
    v, g, H = task.effort_derivatives(u, scale=1e-3)
    np.testing.assert_allclose(v, 3e-5 * (u * u).sum(-1), rtol=1e-15)
    np.testing.assert_allclose(g, 6e-5 * u, rtol=1e-15)
    np.testing.assert_allclose(H, np.broadcast_to(6e-5 * np.eye(3), (5, 3, 3)), rtol=1e-15)


# --------------------------------------------------------------------------- (de)serialization
def test_to_dict_and_from_dict_round_trip_the_evaluation_suite():
    """``train/eval_suite_v1.json`` is the format: every task there reads and writes back."""
    import json
    from pathlib import Path

    suite = json.loads((Path(tasks.__file__).parents[1] / "train" / "eval_suite_v1.json")
                       .read_text())
    for ep in suite["episodes"]:
        task = tasks.Task.from_dict(ep["task"])
        assert task.to_dict() == ep["task"]
        assert json.loads(json.dumps(task.to_dict())) == ep["task"]


@pytest.mark.parametrize("name", TASK_NAMES)
def test_from_dict_inverts_to_dict(name):
    rng = np.random.default_rng(5)
    extra = {"obstacle_delta": 0.05} if name.startswith("obstacle") else {}
    task = sample_task(name, rng, PARAMS, w_final=123.0, **extra)
    again = tasks.Task.from_dict(task.to_dict(), PARAMS)
    assert again == task
    np.testing.assert_array_equal(again.cost_spec, task.cost_spec)
    with pytest.raises(TypeError, match="name"):
        tasks.Task.from_dict({"target": [1.0, 1.0]})
