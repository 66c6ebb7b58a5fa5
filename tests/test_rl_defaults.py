"""benchmarks/rl_defaults.py --quick: trains, evaluates, writes curve.json and the report,
and skips a finished run on rerun."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("matplotlib")

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "rl_defaults.py"


def _load():
    spec = importlib.util.spec_from_file_location("rl_defaults", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_quick_run_writes_curve_and_report(tmp_path, capsys):
    mod = _load()
    out = tmp_path / "rl_defaults"
    argv = ["--quick", "--algo", "ppo", "--env-id", "ArmRod-ReachPoint-v0", "--out", str(out)]
    assert mod.main(argv) == 0
    curve_path = out / "ArmRod-ReachPoint-v0-ppo-s0" / "curve.json"
    curve = json.loads(curve_path.read_text())
    assert curve["finished"] and curve["total_timesteps"] >= 300
    assert curve["eval_seeds"] == [mod.EVAL_SEED0, mod.EVAL_SEED0 + 1]
    pts = curve["points"]
    assert pts[0]["timesteps"] == 0 and pts[-1]["timesteps"] == curve["total_timesteps"]
    for p in pts:
        assert len(p["returns"]) == 2 and 0.0 <= p["success_rate"] <= 1.0
        assert p["median_j_ratio"] > 1.0 - 1e-6  # nothing beats the expert's optimum
    ref = curve["reference"]
    assert len(ref["j_star"]) == 2 and all(j > 0 for j in ref["j_star"])
    assert ref["zero"]["median_return"] < ref["optimum"]["median_return"] < 0
    assert (out / "expert" / "ArmRod-ReachPoint-v0.json").exists()
    assert not (curve_path.parent / "curve.partial.json").exists()
    md = (tmp_path / "rl_defaults.md").read_text()
    assert "| ArmRod-ReachPoint-v0 | ppo | 0 |" in md
    assert (tmp_path / "rl_defaults.png").stat().st_size > 1000

    # a finished run is skipped on rerun: curve.json is left as it was
    before = curve_path.read_text()
    capsys.readouterr()
    assert mod.main(argv) == 0
    assert "skipped" in capsys.readouterr().out
    assert curve_path.read_text() == before

    # a finished run shorter than asked is refused by name, not skipped
    longer = [a for a in argv if a != "--quick"] + ["--timesteps", "5000"]
    assert mod.main(longer) == 2
    assert "fewer than --timesteps 5000" in capsys.readouterr().err
    assert curve_path.read_text() == before


def test_an_interrupted_sac_run_resumes_from_its_checkpoint(tmp_path, capsys):
    """A run stopped after a checkpoint (as at a session's end) resumes on rerun: the points
    before the stop are kept as they were, SAC's replay buffer comes back whole, the
    segment is recorded, and the checkpoint is gone once the run finishes."""
    import numpy as np

    mod = _load()
    out = tmp_path / "rl_defaults"
    argv = ["--algo", "sac", "--env-id", "ArmRod-ReachPoint-v0", "--timesteps", "400",
            "--eval-every", "200", "--eval-episodes", "2", "--no-expert", "--out", str(out)]
    run = out / "ArmRod-ReachPoint-v0-sac-s0"
    assert mod.main([*argv, "--stop-after", "200"]) == 0
    assert not (run / "curve.json").exists()
    state = json.loads((run / "checkpoint" / "state.json").read_text())
    assert state["timesteps"] == 200
    assert [p["timesteps"] for p in state["curve"]["points"]] == [0, 200]
    with np.load(run / "checkpoint" / "buffer.npz") as f:
        # SB3 calls the callback before it stores the step's transition: 199 rows
        assert int(f["pos"]) == 199 and f["observations"].shape[0] == 199
    # another run's settings do not resume from it
    capsys.readouterr()
    assert mod.main([*argv, "--eval-every", "100"]) == 2
    assert "checkpoint of other settings" in capsys.readouterr().err
    assert mod.main(argv) == 0
    assert "resumed from" in capsys.readouterr().out
    curve = json.loads((run / "curve.json").read_text())
    assert [p["timesteps"] for p in curve["points"]] == [0, 200, 400]
    assert curve["points"][:2] == state["curve"]["points"]
    assert curve["segments"] == [{"start": 0, "env_seed": 0},
                                 {"start": 200, "env_seed": mod.RESUME_SEED_STRIDE}]
    assert curve["finished"] and not (run / "checkpoint").exists()


def test_replay_buffer_round_trips_without_pickle(tmp_path):
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import SAC

    from arm_env.train.checkpoint import load_replay_buffer, save_replay_buffer

    env = gym.make("ArmRod-ReachPoint-v0")
    a = SAC("MlpPolicy", env, seed=0, buffer_size=500, learning_starts=50)
    a.learn(120)
    path = save_replay_buffer(a.replay_buffer, tmp_path / "buf.npz")
    b = SAC("MlpPolicy", env, seed=1, buffer_size=500)
    assert load_replay_buffer(b.replay_buffer, path) == 120
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(a.replay_buffer, name),
                                      getattr(b.replay_buffer, name))
    assert (b.replay_buffer.pos, b.replay_buffer.full) == (120, False)
    small = SAC("MlpPolicy", env, seed=1, buffer_size=100)
    with pytest.raises(ValueError, match="buffer size"):
        load_replay_buffer(small.replay_buffer, path)
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a saved replay buffer"):
        load_replay_buffer(b.replay_buffer, tmp_path / "other.npz")
