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
