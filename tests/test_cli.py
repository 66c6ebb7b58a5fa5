"""The ``arm-rod`` command line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from arm_env import cli


def test_help_lists_the_commands(capsys) -> None:
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name in ("main", "demo", "reproduce", "demos", "bc", "ppo", "leaderboard"):
        assert name in out


def test_no_command_is_an_error(capsys) -> None:
    assert cli.main([]) == 2


def test_unknown_command_is_a_clear_error(capsys) -> None:
    with pytest.raises(SystemExit):
        cli.main(["fly"])
    assert "invalid choice" in capsys.readouterr().err


def test_demo_writes_a_frame_strip(tmp_path) -> None:
    from PIL import Image

    assert cli.main(["demo", "--out", str(tmp_path), "--frames", "3"]) == 0
    img = Image.open(tmp_path / "demo.png")
    assert img.size[0] == 3 * img.size[1] // 3  # 3 frames wide, 3 policy rows high
    assert (tmp_path / "demo.gif").stat().st_size > 0


def test_console_script_entry_point() -> None:
    res = subprocess.run([sys.executable, "-m", "arm_env.cli", "--help"], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0 and "leaderboard" in res.stdout


def test_module_prefixed_id_registers_without_import() -> None:
    """Gymnasium 1.x has no plugin entry points; ``arm_env:ArmHoldingRod-v0`` imports us."""
    code = ("import gymnasium as gym; env = gym.make('arm_env:ArmHoldingRod-v0'); "
            "print(env.spec.id, env.observation_space.shape)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    assert "ArmHoldingRod-v0 (9,)" in res.stdout
