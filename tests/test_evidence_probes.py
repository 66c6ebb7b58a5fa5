"""The probes of scripts/evidence that the imitation docs' findings rest on
(docs/imitation.md#the-end-of-the-horizon-2026-12-21)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from arm_env import ArmParams, sample_task
from arm_env._jit import HAVE_NUMBA
from arm_env.baselines.adjoint import cost_and_gradient
from arm_env.baselines.ilqr import solve

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "evidence" / "regret_profile.py"
PARAMS = ArmParams(dt=1e-2, horizon=0.3)  # N = 30


def _probe():
    spec = importlib.util.spec_from_file_location("regret_profile", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _stage_costs(task, params, controls):
    """Per-step costs of a control sequence, through the environment's rewards."""
    from arm_env.train.common import make_env

    env = make_env(task=task, observation="goal", dt=params.dt, horizon=params.horizon,
                   action_bound=1e6)
    try:
        env.reset(seed=0)
        costs, states = [], [np.asarray(task.x_start, np.float64)]
        for u in controls:
            obs, r, *_ = env.step(np.asarray(u, np.float32))
            costs.append(-float(r))
            states.append(np.asarray(env.unwrapped.state, np.float64))
    finally:
        env.close()
    return np.asarray(costs), np.asarray(states)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_achievable_cost_is_flat_on_the_plan_and_rises_off_it() -> None:
    """``A(k)`` (the cost so far plus the expert's optimum of the rest) along the expert's
    own plan stays at ``J*`` (the principle of optimality), bounded or not; along a perturbed
    episode it starts at ``J*``, never exceeds that episode's ``J`` and ends at it, the
    bounded ``A`` is never below the free one and, with a bound below the re-solves' peak
    actions, above it somewhere; the controls returned cost the lowest free ``A``."""
    mod = _probe()
    task = sample_task("reach_point", np.random.default_rng(5), params=PARAMS)
    plan = solve(task, PARAMS)
    costs, states = _stage_costs(task, PARAMS, plan.controls.astype(np.float32))
    res = mod.achievable(task, PARAMS, plan, states, plan.controls.astype(np.float32), costs,
                         bound=1e4, every=3)
    ks = np.flatnonzero(np.isfinite(res["free"]))
    assert len(ks) >= 10 and ks[-1] == PARAMS.n_steps
    np.testing.assert_allclose(res["free"][ks], plan.cost, rtol=1e-4)
    np.testing.assert_allclose(res["bounded"][ks], plan.cost, rtol=1e-4)
    noisy = plan.controls + np.random.default_rng(0).normal(0, 100, plan.controls.shape)
    costs, states = _stage_costs(task, PARAMS, noisy.astype(np.float32))
    J = costs.sum()
    assert J > 1.5 * plan.cost
    for bound in (1e4, 0.3 * np.abs(plan.controls).max()):
        res = mod.achievable(task, PARAMS, plan, states, noisy.astype(np.float32), costs,
                             bound=bound, every=3)
        free, bounded = res["free"], res["bounded"]
        assert free[0] == pytest.approx(plan.cost, rel=1e-4)
        assert free[-1] == bounded[-1] == pytest.approx(J, rel=1e-12)
        assert np.nanmax(bounded) <= J * (1 + 1e-9)
        assert np.all(bounded[ks] >= free[ks] * (1 - 1e-9))
        assert free[PARAMS.n_steps - 1] > free[0] * 1.01  # the noise's cost is lost on the way
        assert cost_and_gradient(task, PARAMS, res["controls"])[0] == pytest.approx(
            np.nanmin(free), rel=1e-6)
    assert np.any(bounded[ks] > free[ks] * 1.01)  # the tight bound costs something


def _sensitivity():
    path = SCRIPT.parent / "plan_sensitivity.py"
    spec = importlib.util.spec_from_file_location("plan_sensitivity", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_plan_sensitivity_law_reproduces_the_plan_and_noise_costs() -> None:
    """The probe's closed-loop law with no error replays the plan (its ``J``, its final
    gripper); white or biased errors cost more on average (the plan is a minimum)."""
    from arm_env.dynamics import gripper_position

    mod = _sensitivity()
    task = sample_task("reach_point", np.random.default_rng(3), params=PARAMS)
    plan = solve(task, PARAMS)
    rng = np.random.default_rng(0)
    J, dist = mod.closed_loop_costs(task, PARAMS, plan, 0.0, "white", 3, rng)
    np.testing.assert_allclose(J, plan.cost, rtol=1e-9)
    final = np.linalg.norm(gripper_position(PARAMS, plan.states[-1]) - task.target_point)
    np.testing.assert_allclose(dist, final, rtol=1e-9, atol=1e-12)
    for kind in mod.KINDS:
        J, _ = mod.closed_loop_costs(task, PARAMS, plan, 0.3, kind, 16, rng)
        assert J.shape == (16,) and np.all(np.isfinite(J))
        assert J.mean() > plan.cost * 1.001


def test_plan_sensitivity_learner_errors_are_relative_to_the_plan() -> None:
    """A policy that returns the plan's own controls has error 0; one offset by a constant
    ``c`` has ``|c| / |RMS(ubar)|`` at every step; the state a policy returns is passed back,
    ``episode_start`` only at the first step."""
    mod = _sensitivity()
    task = sample_task("reach_point", np.random.default_rng(4), params=PARAMS)
    plan = solve(task, PARAMS)
    offset = np.array([3.0, -4.0, 0.0])

    class Replay:
        def __init__(self, shift):
            self.shift, self.starts = shift, []

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            k = round(float(obs[9]) * PARAMS.n_steps)
            assert np.allclose(obs[:9], plan.states[k], rtol=1e-6, atol=1e-5)
            assert state == (None if k == 0 else k - 1)
            self.starts.append(bool(episode_start[0]))
            return plan.controls[k] + self.shift, k

    exact = Replay(0.0)
    assert np.all(mod.learner_errors(exact, task, plan, PARAMS) < 1e-5)
    assert exact.starts == [True] + [False] * (PARAMS.n_steps - 1)
    rms = np.linalg.norm(np.sqrt((plan.controls ** 2).mean(axis=0)))
    errs = mod.learner_errors(Replay(offset), task, plan, PARAMS)
    np.testing.assert_allclose(errs, 5.0 / rms, rtol=1e-5)


def _script(name: str):
    path = Path(__file__).resolve().parents[1] / "scripts" / "evidence" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fit_residual_errors_are_relative_to_each_plan_with_the_held_mode() -> None:
    """``fit_residual.plan_errors``: a network that returns each plan's control at its state
    (read from the phase and the held mode's one-hot) has error 0; offset by ``c`` it has
    ``|c| / |RMS(ubar)|`` per plan; the one-hot the network sees is the mode given."""
    torch = pytest.importorskip("torch")
    from arm_env.train.dagger import Plan

    mod = _script("fit_residual")
    tasks = [sample_task("reach_point", np.random.default_rng(s), params=PARAMS) for s in (6, 7)]
    sols = [solve(t, PARAMS) for t in tasks]
    plans = [Plan(t, s.controls, s.states, s.gains, s.cost, 0.0) for t, s in zip(tasks, sols)]
    table = torch.tensor(np.stack([p.controls for p in plans]), dtype=torch.float32)

    class Lookup(torch.nn.Module):
        def forward(self, z):
            k = torch.round(z[:, 9] * PARAMS.n_steps).long()
            mode = z[:, 17:].argmax(1)
            assert torch.all(z[:, 17:].sum(1) == 1)
            return table[mode, k]  # plan i under mode i

    class Gate:
        n_modes = 2

        def one_hot(self, modes):
            return np.eye(2, dtype=np.float32)[modes]

    class Policy:
        gate, net = Gate(), Lookup()
        obs_mean, obs_std = np.zeros(19, np.float32), np.ones(19, np.float32)
        act_mean, act_std = np.zeros(3, np.float32), np.ones(3, np.float32)
        action_low, action_high = np.full(3, -1e6), np.full(3, 1e6)

    errs = mod.plan_errors(Policy(), plans, np.array([0, 1]), PARAMS)
    assert errs.shape == (2, PARAMS.n_steps) and np.all(errs < 1e-5)
    swapped = mod.plan_errors(Policy(), plans, np.array([1, 0]), PARAMS)
    assert np.all(np.median(swapped, axis=1) > 1e-3)  # the other plan's controls
    Policy.act_mean = np.array([3.0, -4.0, 0.0], np.float32)
    shifted = mod.plan_errors(Policy(), plans, np.array([0, 1]), PARAMS)
    for i, p in enumerate(plans):
        rms = np.linalg.norm(np.sqrt((p.controls ** 2).mean(axis=0)))
        np.testing.assert_allclose(shifted[i], 5.0 / rms, rtol=1e-4)


def test_score_models_ensemble_is_the_mean_action_with_each_members_state() -> None:
    """``score_models.MeanPolicy``: the mean of its members' actions; each member gets its
    own state back (a mode-gated model's modes) and the episode start."""
    mod = _script("score_models")

    class Member:
        def __init__(self, action, tag):
            self.action, self.tag, self.seen = np.asarray(action, np.float32), tag, []

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.seen.append((state, bool(np.asarray(episode_start)[0])))
            return self.action, self.tag

    a, b = Member([1.0, 2.0, 3.0], "a"), Member([3.0, 0.0, -1.0], "b")
    ens = mod.MeanPolicy([a, b])
    act, state = ens.predict(np.zeros(17), episode_start=np.array([True]))
    np.testing.assert_array_equal(act, [2.0, 1.0, 1.0])
    assert state == ["a", "b"]
    ens.predict(np.zeros(17), state=state, episode_start=np.array([False]))
    assert a.seen == [(None, True), ("a", False)] and b.seen == [(None, True), ("b", False)]
