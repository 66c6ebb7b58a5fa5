"""Potential-based shaping (``TerminalCostShaping``): the shaped return is the environment's
return plus a constant of the instance, on every RL-ready id and on diverging episodes; the
rl-zoo3 ``env_wrapper`` key takes exactly the project's shaping wrappers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import arm_env  # noqa: F401  (registers the ids)
from arm_env.registration import RL_IDS
from arm_env.train.wrappers import TerminalCostShaping

SHAPING = "arm_env.train.wrappers.TerminalCostShaping"


def _episode(env: gym.Env, seed: int, actions: np.ndarray) -> tuple[list, list, dict]:
    obs, _ = env.reset(seed=seed)
    seen, rewards, info = [obs], [], {}
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        seen.append(obs)
        rewards.append(float(r))
        if terminated or truncated:
            break
    return seen, rewards, info


@pytest.mark.parametrize("env_id", sorted(RL_IDS.values()))
@pytest.mark.parametrize("kind", ["random", "diverging"])
def test_shaped_return_is_the_return_plus_a_constant_of_the_instance(env_id: str,
                                                                    kind: str) -> None:
    plain, shaped = gym.make(env_id), TerminalCostShaping(gym.make(env_id))
    rng = np.random.default_rng(3)
    n = plain.spec.max_episode_steps
    actions = (rng.uniform(-0.3, 0.3, (n, 3)) if kind == "random" else np.ones((n, 3))
               ).astype(np.float32)
    obs0, r0, info0 = _episode(plain, 11, actions)
    shaped.reset(seed=11)
    base = shaped.unwrapped
    phi1 = -float(base.task.terminal_cost(base.params, base.state))
    obs1, r1, info1 = _episode(shaped, 11, actions)
    assert len(r1) == len(r0) and np.array_equal(np.array(obs1), np.array(obs0))
    assert info1["unshaped_reward"] == pytest.approx(r0[-1], rel=1e-12)
    assert info1["diverged"] == info0["diverged"] == (kind == "diverging")
    assert sum(r1) == pytest.approx(sum(r0) - phi1, rel=1e-9, abs=1e-9)
    # the shaping moves reward earlier: not the same per-step rewards
    assert not np.allclose(r1, r0)


def test_shaping_needs_a_reset() -> None:
    env = TerminalCostShaping(gym.make("ArmRod-ReachPoint-v0"))
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3, dtype=np.float32))


def test_zoo_env_wrapper_takes_only_the_shaping_wrappers(tmp_path) -> None:
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("yaml")
    from arm_env.train.zoo import HYPERPARAMS_DIR, build_model, env_wrappers, load_hyperparams

    assert env_wrappers(None) == []
    assert env_wrappers(SHAPING) == [TerminalCostShaping]
    assert env_wrappers([SHAPING]) == env_wrappers([{SHAPING: {}}]) == [TerminalCostShaping]
    for bad, match in [("os.system", "not supported"), ([{"os.system": None}], "not supported"),
                       ([{SHAPING: {"gamma": 0.9}}], "takes no arguments"), (3, "not supported")]:
        with pytest.raises(ValueError, match=match):
            env_wrappers(bad)
    file = tmp_path / "ppo.yml"
    file.write_text("ArmRod-ReachPoint-v0:\n  n_timesteps: 1000\n  env_wrapper: "
                    "rl_zoo3.wrappers.TimeFeatureWrapper\n")
    with pytest.raises(ValueError, match="TimeFeatureWrapper.*not supported"):
        load_hyperparams("ppo", "ArmRod-ReachPoint-v0", file)
    # the committed shaped file: its training environments are shaped, inside the Monitor
    hp = load_hyperparams("ppo", "ArmRod-ReachPoint-v0", HYPERPARAMS_DIR / "shaped" / "ppo.yml")
    model, venv = build_model("ppo", "ArmRod-ReachPoint-v0", hp, 0, {"n_envs": 2})
    env = venv.venv.envs[0]
    assert isinstance(env, TerminalCostShaping) and type(env.env).__name__ == "Monitor"
    venv.close()
