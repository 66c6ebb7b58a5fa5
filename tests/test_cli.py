"""The ``arm-rod`` command line."""

from __future__ import annotations

import subprocess
import sys

import pytest

from arm_env.train import cli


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
    import gymnasium as gym
    from PIL import Image

    assert cli.main(["demo", "--out", str(tmp_path), "--frames", "3"]) == 0
    env = gym.make("ArmHoldingRod-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame_h, frame_w = env.render().shape[:2]
    img = Image.open(tmp_path / "demo.png")
    assert img.size == (3 * frame_w, 3 * frame_h)  # 3 frames wide, 3 policy rows high
    gif = Image.open(tmp_path / "demo.gif")
    assert gif.n_frames == 3  # the random policy's frames at steps 0, N/2, N


def test_output_path_that_is_a_file_is_one_clear_line(tmp_path, capsys) -> None:
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("x")
    assert cli.main(["demo", "--out", str(blocker / "out"), "--frames", "2",
                     "--no-expert"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("arm-rod demo: error: ") and str(blocker) in err
    assert "\n" not in err and "Traceback" not in err


def test_describe_os_error_names_both_paths() -> None:
    exc = OSError(28, "No space left on device", "/data/a.tmp", None, "/data/a")
    assert cli.describe_os_error(exc) == "No space left on device: '/data/a.tmp' -> '/data/a'"
    assert cli.describe_os_error(FileNotFoundError(2, "No such file", "x.json")) == \
        "No such file: 'x.json'"


def test_console_script_entry_point() -> None:
    res = subprocess.run([sys.executable, "-m", "arm_env.train.cli", "--help"], capture_output=True,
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
