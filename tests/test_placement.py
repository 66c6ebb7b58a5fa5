"""Random obstacle placement (arm_env/placement.py) and its check, scripts/obstacle_relevance.py."""

from __future__ import annotations

import importlib.util
import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from arm_env import placement
from arm_env.dynamics import gripper_position
from arm_env.params import ArmParams
from arm_env.tasks import make_task

PARAMS = ArmParams()
REACH = sum(PARAMS.lengths)
SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "obstacle_relevance.py"


def _script():
    spec = importlib.util.spec_from_file_location("obstacle_relevance", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def script():
    return _script()


def _instances(script, count: int, seed: int = 123):
    return [script.draw_instance(PARAMS, np.random.default_rng([seed, i])) for i in range(count)]


@pytest.mark.parametrize("where", placement.PLACEMENTS)
def test_deterministic_given_the_rng(script, where):
    for xs, target in _instances(script, 20):
        a = placement.place_obstacle(PARAMS, xs, target, np.random.default_rng(7), placement=where)
        b = placement.place_obstacle(PARAMS, xs, target, np.random.default_rng(7), placement=where)
        c = placement.place_obstacle(PARAMS, xs, target, np.random.default_rng(8), placement=where)
        assert a == b and a != c
        assert all(isinstance(v, float) for v in a)
    with pytest.raises(ValueError, match="unknown placement"):
        placement.place_obstacle(PARAMS, xs, target, np.random.default_rng(7), placement="x")


@pytest.mark.parametrize("where", placement.PLACEMENTS)
def test_fast(script, where):
    inst = _instances(script, 50)
    rng = np.random.default_rng(0)
    placement.place_obstacle(PARAMS, *inst[0], rng, placement=where)  # warm
    t0 = time.perf_counter()
    for xs, target in inst * 4:
        placement.place_obstacle(PARAMS, xs, target, rng, placement=where)
    per_call = (time.perf_counter() - t0) / (4 * len(inst))
    assert per_call < 1e-3, f"{per_call * 1e6:.0f} us per placement"


@pytest.mark.parametrize("where", placement.PLACEMENTS)
def test_start_and_target_clear_and_radius_in_range(script, where):
    rng = np.random.default_rng(1)
    margin = placement.CLEARANCE * REACH
    for xs, target in _instances(script, 300):
        cx, cy, r = placement.place_obstacle(PARAMS, xs, target, rng, placement=where)
        radius = placement.ON_APPROACH.get(where, (placement.RADIUS,))[0]
        assert radius[0] * REACH <= r <= radius[1] * REACH
        start = gripper_position(PARAMS, xs)
        assert math.hypot(start[0] - cx, start[1] - cy) > r + margin
        assert math.hypot(target[0] - cx, target[1] - cy) > r + margin
        task = make_task("obstacle", PARAMS, x_start=xs, target=target, obstacle=(cx, cy, r))
        assert task.obstacle == (cx, cy, r)


@pytest.mark.parametrize("where", placement.PLACEMENTS)
def test_centre_on_the_approximate_path(script, where):
    rng = np.random.default_rng(2)
    coef = placement.COEFS[where]
    lo, hi = placement.FRACTION if where == "path" else (placement.FRACTION_MIN, 1.0)
    u = np.linspace(lo, hi, 4001)
    for xs, target in _instances(script, 50):
        cx, cy, r = placement.place_obstacle(PARAMS, xs, target, rng, placement=where)
        path = placement.approximate_path(PARAMS, xs, target, u, coef)
        k = int(np.argmin(np.hypot(path[:, 0] - cx, path[:, 1] - cy)))
        assert np.hypot(path[k, 0] - cx, path[k, 1] - cy) < 1e-3
        start = placement.start_gripper(PARAMS, xs)
        e, n, length = script.segment_frame(start, target)
        if where in placement.ON_APPROACH and u[k] > placement.FRACTION_MIN + 1e-3:
            # the circle's edge lies delta in APPROACH (CLOSE_APPROACH) times the reach
            # beyond the target clearance
            approach = placement.ON_APPROACH[where][1]
            delta = (1 - u[k]) * length - r - placement.CLEARANCE * REACH
            assert approach[0] * REACH - 2e-3 <= delta
            assert delta <= approach[1] * REACH + 2e-3
        # the path runs from the start gripper to the target and bulges by c L at u = 1/2
        ends = placement.approximate_path(PARAMS, xs, target, [0.0, 1.0], coef)
        np.testing.assert_allclose(ends, [gripper_position(PARAMS, xs), target], atol=1e-12)
        mid = placement.approximate_path(PARAMS, xs, target, 0.5, coef)
        assert (mid - start) @ n == pytest.approx(
            placement.bulge(PARAMS, xs, target, coef) * length)


def test_bulge_bends_right_for_a_target_above_the_start():
    """The calibrated bulge puts the centre right of the segment (away from the shoulder)."""
    xs = np.array([-1.4] * 3 + [0.0] * 6)
    assert placement.bulge(PARAMS, xs, (1.6, 1.2)) < -0.1
    assert placement.bulge(PARAMS, xs, (1.6, 1.2), placement.BULGE_COEF_WIDE) < -0.05
    # outside the calibration domain the features are clipped: phi = 170 deg acts as 90 deg
    rho = 1.5
    far = placement.bulge(PARAMS, xs, (rho * math.cos(math.radians(170)),
                                       rho * math.sin(math.radians(170))))
    assert far == pytest.approx(placement.bulge(PARAMS, xs, (0.0, rho)), abs=1e-12)


def test_impossible_placement_raises():
    xs = np.array([-1.4] * 3 + [0.0] * 6)
    start = gripper_position(PARAMS, xs)
    with pytest.raises(ValueError, match="could not place"):
        placement.place_obstacle(PARAMS, xs, tuple(start + [0.05, 0.0]),
                                 np.random.default_rng(0), max_draws=50)


def test_fit_recovers_known_coefficients(script):
    """`--fit`'s least squares gives back the coefficients of paths made by the model."""
    rng = np.random.default_rng(3)
    true = placement.BULGE_COEF * (1 + 0.2 * rng.standard_normal(placement.BULGE_COEF.size))
    inst = _instances(script, 60, seed=5)
    u = np.linspace(0.0, 1.0, 1001)
    paths = [placement.approximate_path(PARAMS, xs, t, u, true) for xs, t in inst]
    coef = script.fit_bulge(PARAMS, [xs for xs, _ in inst], [t for _, t in inst], paths)
    for xs, t in inst:
        assert placement.bulge(PARAMS, xs, t, coef) == pytest.approx(
            placement.bulge(PARAMS, xs, t, true), abs=1e-6)


def test_quick_run_writes_its_report(script, tmp_path, capsys):
    out, saved = tmp_path / "relevance.md", tmp_path / "run.npz"
    assert script.main(["--quick", "--out", str(out), "--save", str(saved)]) == 0
    text = out.read_text()
    assert "barrier-free optimum enters the obstacle" in text
    assert "--quick" in text and "| 3 |" in text  # the command and the 4th instance's row
    assert out.with_suffix(".png").stat().st_size > 10_000
    with np.load(saved) as data:
        assert data["path_free"].shape == (4, PARAMS.n_steps + 1, 2)
    capsys.readouterr()
    assert script.main(["--fit", str(saved)]) == 0
    assert "BULGE_COEF = np.array([" in capsys.readouterr().out


# default_rng(25907) draws, as the first target of an obstacle instance, one too close to the
# start for any obstacle (found by scanning seeds: about one draw in 70 000 is such a target)
NO_ROOM_SEED = 25907


def test_a_target_without_room_for_an_obstacle_is_redrawn_not_raised() -> None:
    import gymnasium as gym

    import arm_env  # noqa: F401  (registers the ids)
    from arm_env.tasks import THETA_START, sample_task, workspace_radii

    params = ArmParams(dt=1e-2)
    # replay sample_task's first draws: the start, then the first target
    rng = np.random.default_rng(NO_ROOM_SEED)
    xs = np.concatenate([np.asarray(THETA_START) + rng.uniform(-0.2, 0.2, 3), np.zeros(6)])
    inner, outer = (round(r, 12) for r in workspace_radii(params))
    radius = rng.uniform(max(outer * 4 / 10, inner + outer / 20), outer * 9 / 10)
    angle = rng.uniform(-np.pi / 3, np.pi / 2)
    first = (radius * np.cos(angle), radius * np.sin(angle))
    with pytest.raises(placement.PlacementError, match="could not place an obstacle"):
        placement.place_obstacle(params, xs, first, rng)
    for name in ("obstacle", "obstacle_less"):
        for where in ("close", "approach", "segment"):  # segment's smaller circles fit at once
            task = sample_task(name, np.random.default_rng(NO_ROOM_SEED), params,
                               obstacle_placement=where)
            assert np.allclose(task.x_start, xs)
            assert (task.target_point != first) == (where != "segment")
            s = gripper_position(params, np.asarray(task.x_start))
            cx, cy, r = task.obstacle
            for p in (s, task.target_point):
                assert math.hypot(p[0] - cx, p[1] - cy) > r  # both outside the obstacle
    # the RL ids draw their instance the same way: this reset used to raise mid-training
    env = gym.make("ArmRod-Obstacle-v1")
    env.reset(seed=NO_ROOM_SEED)
    assert env.unwrapped.task.obstacle is not None
    # an instance that fits at once keeps its draws (suite and training instances unchanged)
    a = sample_task("obstacle", np.random.default_rng(7), params)
    assert a.obstacle == placement.place_obstacle(
        params, np.asarray(a.x_start), a.target_point, _rng_after_target(7, params))


def _rng_after_target(seed: int, params: ArmParams) -> np.random.Generator:
    from arm_env.tasks import workspace_radii

    rng = np.random.default_rng(seed)
    rng.uniform(-0.2, 0.2, 3)
    inner, outer = (round(r, 12) for r in workspace_radii(params))
    rng.uniform(max(outer * 4 / 10, inner + outer / 20), outer * 9 / 10)
    rng.uniform(-np.pi / 3, np.pi / 2)
    return rng
