"""``scripts/ppo_sweep.py --quick``: a variant runs as grid jobs with its change on top of the
committed PPO settings, and the summary and figure are written."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]


def _sweep():
    spec = importlib.util.spec_from_file_location("ppo_sweep", ROOT / "scripts" / "ppo_sweep.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_sweep_runs_a_variant_and_writes_the_summary(tmp_path: Path) -> None:
    sweep = _sweep()
    out = tmp_path / "sweep"
    assert sweep.main(["--variants", "gamma999", "--seeds", "0", "--timesteps", "256",
                       "--eval-every", "128", "--out", str(out), "--quick",
                       "--no-progress"]) == 0
    job = json.loads((out / "gamma999" / "runs" / "ArmRod-ReachPoint-v0" / "ppo" / "s0" /
                      "job.json").read_text())
    hp = job["hyperparams"]
    assert hp["gamma"] == 0.999 and hp["gae_lambda"] == 0.98  # the variant's change
    assert hp["n_envs"] == 2 and hp["normalize"]  # --quick on top of the committed file
    md = (tmp_path / "sweep-256.md").read_text()
    assert "| gamma999 | gamma 0.999" in md and "| base (train/hyperparams/ppo.yml) |" in md
    assert (tmp_path / "sweep-256.png").stat().st_size > 10_000
    with pytest.raises(SystemExit):
        sweep.main(["--variants", "nope"])


def test_quick_sac_sweep_trains_behind_the_kinematic_observation(tmp_path: Path) -> None:
    sweep = _sweep()
    out = tmp_path / "sac"
    assert sweep.main(["--algo", "sac", "--variants", "kin", "--seeds", "0", "--timesteps",
                       "256", "--eval-every", "128", "--out", str(out), "--quick",
                       "--no-progress"]) == 0
    folder = out / "kin" / "runs" / "ArmRod-ReachPoint-v0" / "sac" / "s0"
    hp = json.loads((folder / "job.json").read_text())["hyperparams"]
    assert hp["env_wrapper"] == "arm_env.train.wrappers.KinematicObservation"
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["observation_wrappers"] == [hp["env_wrapper"]]
    md = (tmp_path / "sac-256.md").read_text()
    assert md.startswith("# SAC sweep") and "| kin | the observation with" in md
    with pytest.raises(SystemExit):
        sweep.main(["--algo", "sac", "--variants", "gamma999"])  # a PPO variant


def test_quick_sweep_on_reach_state_behind_its_target_state_features(tmp_path: Path) -> None:
    sweep = _sweep()
    out = tmp_path / "sweep"
    assert sweep.main(["--env-id", "ArmRod-ReachState-v0", "--variants", "target-lin-b8k",
                       "--seeds", "0", "--timesteps", "256", "--eval-every", "128", "--out",
                       str(out), "--quick", "--no-progress"]) == 0
    folder = out / "target-lin-b8k" / "runs" / "ArmRod-ReachState-v0" / "ppo" / "s0"
    hp = json.loads((folder / "job.json").read_text())["hyperparams"]
    assert hp["env_wrapper"] == "arm_env.train.wrappers.TargetStateObservation"
    assert hp["learning_rate"] == "lin_3e-4" and hp["n_envs"] == 16
    md = (tmp_path / "sweep-ReachState-256.md").read_text()  # the id in the name
    assert md.startswith("# PPO sweep on ArmRod-ReachState-v0")
    assert "| target-lin-b8k | kin-lin-b8k with reach_state's features" in md
