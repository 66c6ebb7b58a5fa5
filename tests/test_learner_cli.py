"""The learners' command lines (``arm-rod bc``, ``ppo``, ``leaderboard``): bad numbers and
missing files end in one line naming the flag or path; ``--quick`` never overrides an
explicit flag; a failed run leaves the previous output folder exactly as it was."""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
torch.set_num_threads(1)

from arm_env.train import bc, figures, policies, ppo, reports  # noqa: E402
from arm_env.train import leaderboard as lb  # noqa: E402
from arm_env.train import records as records_mod  # noqa: E402
from arm_env.train import suite as suite_mod  # noqa: E402


def _refused(main, argv: list[str], capsys) -> str:
    """``main(argv)`` exits with argparse's usage error; its message (one line)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err.strip().splitlines()[-1]


def _error_line(main, argv: list[str], capsys) -> str:
    """``main(argv)`` returns 2 with one error line on stderr; that line."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


# ---------------------------------------------------------------------- bc
@pytest.mark.parametrize(("flag", "value"), [
    ("--epochs", "0"), ("--epochs", "-1"), ("--hidden", "0"), ("--hidden", "-4"),
    ("--batch-size", "0"), ("--val-fraction", "2"), ("--val-fraction", "-0.5"),
    ("--val-fraction", "1"), ("--lr", "nan"), ("--lr", "inf"), ("--lr", "0"),
    ("--max-episodes", "0"), ("--seed", "-1"), ("--weight-decay", "-0.001"),
    ("--epochs", "2.5"),
])
def test_bc_refuses_bad_numbers(flag: str, value: str, capsys) -> None:
    line = _refused(bc.main, [flag, value, "--no-progress"], capsys)
    assert line.startswith(f"arm-rod bc: error: argument {flag}") and repr(value) in line


def _bc_args(argv: list[str]) -> argparse.Namespace:
    return bc.add_arguments(argparse.ArgumentParser()).parse_args(argv)


def test_bc_quick_keeps_explicit_flags() -> None:
    quick = bc.config_from_args(_bc_args(["--quick"]))
    assert (quick.epochs, quick.hidden, quick.max_episodes) == (3, (64, 64), 8)
    cfg = bc.config_from_args(_bc_args(["--quick", "--epochs", "7", "--hidden", "5", "6",
                                        "--max-episodes", "2", "--lr", "0.01",
                                        "--val-fraction", "0.5"]))
    assert (cfg.epochs, cfg.hidden, cfg.max_episodes, cfg.lr, cfg.val_fraction) == \
        (7, (5, 6), 2, 0.01, 0.5)
    assert cfg.batch_size == quick.batch_size  # not given: the quick setting
    full = bc.config_from_args(_bc_args(["--batch-size", "32"]))
    assert full.batch_size == 32 and full.epochs == bc.BCConfig().epochs


@pytest.mark.parametrize("change", [{"epochs": 0}, {"hidden": (0,)}, {"batch_size": 0},
                                    {"val_fraction": 1.5}, {"lr": float("nan")},
                                    {"max_episodes": -1}, {"datasets": []}])
def test_bc_config_validates_programmatic_settings(change: dict) -> None:
    name = next(iter(change))
    with pytest.raises(ValueError, match=f"BC setting {name} must be"):
        bc.BCConfig(**change).validate()


# ---------------------------------------------------------------------- ppo
@pytest.mark.parametrize(("flag", "value"), [("--timesteps", "0"), ("--timesteps", "-5"),
                                             ("--seed", "-1"), ("--task", "fly")])
def test_ppo_refuses_bad_flags(flag: str, value: str, capsys) -> None:
    line = _refused(ppo.main, [flag, value, "--no-progress"], capsys)
    assert line.startswith(f"arm-rod ppo: error: argument {flag}")


def test_ppo_config_errors_name_the_file(tmp_path: Path, capsys) -> None:
    out = str(tmp_path / "run")
    missing = tmp_path / "nope.yaml"
    err = _error_line(ppo.main, ["--config", str(missing), "--out", out], capsys)
    assert err == f"arm-rod ppo: error: PPO hyperparameter file {missing} not found"
    broken = tmp_path / "broken.yaml"
    broken.write_text("reach_point: [unclosed\n")
    err = _error_line(ppo.main, ["--config", str(broken), "--out", out], capsys)
    assert str(broken) in err and "not valid YAML" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text(ppo.CONFIG_PATH.read_text().replace("n_envs: 8", "n_envs: 0"))
    err = _error_line(ppo.main, ["--config", str(bad), "--out", out], capsys)
    assert f"{bad} (reach_point): n_envs must be an integer >= 1, got 0" in err
    assert not (tmp_path / "run").exists()


def _tree(folder: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _old_run(out: Path) -> dict[str, str]:
    (out / "checkpoints").mkdir(parents=True)
    (out / "model.zip").write_bytes(b"old model")
    (out / "vecnormalize.pkl").write_bytes(b"old stats")
    (out / "meta.json").write_text('{"format": "arm-rod-sb3-v1", "timesteps": 1}')
    (out / "checkpoints" / "ppo_999_steps.zip").write_bytes(b"old checkpoint")
    return _tree(out)


def test_ppo_failure_mid_run_leaves_the_old_folder(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "run"
    before = _old_run(out)
    written: list[list[str]] = []

    def boom(curve, path, title=""):  # after model, statistics, meta and curve.json
        written.append(sorted(p.name for p in Path(path).parent.iterdir()))
        raise RuntimeError("disk fault while drawing")

    monkeypatch.setattr(ppo, "plot_curve", boom)
    with pytest.raises(RuntimeError, match="disk fault"):
        ppo.train("reach_point", out, quick=True, timesteps=512, progress=False)
    assert {"model.zip", "best_model.zip", "vecnormalize.pkl", "meta.json"} <= set(written[0])
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]  # no temporary folder left
    monkeypatch.undo()
    ppo.train("reach_point", out, quick=True, timesteps=512, progress=False)
    after = _tree(out)
    assert "checkpoints/ppo_999_steps.zip" not in after  # the old run is gone whole
    assert after["model.zip"] != before["model.zip"] and "curve.png" in after
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert ppo.SB3Policy(out).predict(np.zeros(17))[0].shape == (3,)


def test_ppo_refuses_to_replace_a_foreign_folder(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"holds files a PPO run does not write \(notes.txt\)"):
        ppo.train("reach_point", tmp_path, quick=True, timesteps=256, progress=False)
    assert (tmp_path / "notes.txt").read_text() == "mine"


# ---------------------------------------------------------------------- leaderboard
@pytest.mark.parametrize(("flag", "value"), [("--bc-demos", "-1"), ("--bc-demos", "0"),
                                             ("--ppo-timesteps", "0"), ("--seed", "-2")])
def test_leaderboard_refuses_bad_numbers_by_their_flag(flag: str, value: str, capsys) -> None:
    line = _refused(lb.main, ["--quick", flag, value], capsys)
    assert line.startswith(f"arm-rod leaderboard: error: argument {flag}")
    assert "--episodes" not in line


def test_leaderboard_missing_files_are_one_line(tmp_path: Path, capsys) -> None:
    out = ["--out", str(tmp_path / "out"), "--no-progress"]
    suite = tmp_path / "no_suite.json"
    err = _error_line(lb.main, ["--suite", str(suite), *out], capsys)
    assert err == f"arm-rod leaderboard: error: evaluation suite {suite} not found"
    config = tmp_path / "no_ppo.yaml"
    err = _error_line(lb.main, ["--quick", "--ppo-config", str(config), *out], capsys)
    assert err == f"arm-rod leaderboard: error: PPO hyperparameter file {config} not found"
    work = tmp_path / "work"
    err = _error_line(lb.main, ["--redraw", "--work", str(work), *out], capsys)
    assert str(work / "records.npz") in err and "not found" in err
    err = _error_line(lb.main, ["--quick", "--no-train", "--policy", "x=gone.pt", *out],
                      capsys)
    assert "policy x: BC model file gone.pt not found" in err
    err = _error_line(lb.main, ["--quick", "--no-train", "--policy",
                                f"x={tmp_path / 'gone.zip'}", *out], capsys)
    assert f"policy x: SB3 model {tmp_path / 'gone.zip'} not found" in err
    err = _error_line(lb.main, ["--quick", "--no-train", "--policy", "zero=a:b", *out], capsys)
    assert "row name 'zero' is taken" in err
    err = _error_line(lb.main, ["--quick", "--no-train", "--vecnormalize", "y=v.pkl", *out],
                      capsys)
    assert "no --policy y=... row" in err
    err = _error_line(lb.main, ["--quick", "--no-train", "--policy", "x=no_such_mod:make",
                                *out], capsys)
    assert "policy x: cannot load entry point 'no_such_mod:make'" in err
    assert not (tmp_path / "out").exists()


def _synthetic_run() -> tuple[list[dict], dict, list[policies.PolicyEntry], dict]:
    """Records of two policies on the quick suite (no evaluation: made-up numbers)."""
    suite = suite_mod.load_suite(quick=True)
    rng = np.random.default_rng(0)
    entries = [policies.PolicyEntry(n, lambda env: None, "state", None, f"{n} row")
               for n in ("zero", "mine")]
    records, refs = [], {}
    for ep in suite["episodes"]:
        refs[ep["id"]] = {"optimal_return": -1.0, "zero_return": -10.0}
        for k, e in enumerate(entries):
            ret = -10.0 + 8.0 * k + rng.normal()
            records.append({"track": "nominal", "policy": e.name, "task": ep["task"]["name"],
                            "episode": ep["id"], "return": ret,
                            "normalized_score": (ret + 10.0) / 9.0,
                            "cost_gap_pct": 100.0 * (ret + 1.0) / -1.0, "success": bool(k),
                            "distance": float("nan") if k else 0.1, "diverged": False,
                            "wall_s": 0.01,
                            "path": np.cumsum(rng.normal(scale=0.01, size=(101, 2)), axis=0)})
    return records, refs, entries, suite


def test_records_round_trip_and_redraw(tmp_path: Path) -> None:
    records, refs, entries, suite = _synthetic_run()
    run = {"command": "test", "work": str(tmp_path / "work"), "training": {}}
    path = tmp_path / "work" / records_mod.RECORDS_FILE
    records_mod.save_records(path, records, refs, entries, suite, run)
    loaded = records_mod.load_records(path)
    assert len(loaded["records"]) == len(records)
    for a, b in zip(loaded["records"], records, strict=True):
        np.testing.assert_array_equal(a["path"], b["path"])
        assert {k: v for k, v in a.items() if k not in ("path", "distance")} == \
            {k: v for k, v in b.items() if k not in ("path", "distance")}
    direct = reports.write_reports(records, refs, entries, suite, tmp_path / "a", run)
    redrawn = lb.redraw(tmp_path / "work", tmp_path / "b")
    assert direct["md"].read_text() == redrawn["md"].read_text()
    assert direct["csv"].read_text() == redrawn["csv"].read_text()


def test_reports_failure_mid_write_leaves_the_old_reports(tmp_path: Path, monkeypatch) -> None:
    records, refs, entries, suite = _synthetic_run()
    out = tmp_path / "results"
    out.mkdir()
    (out / "reproduction.md").write_text("another command's file")
    reports.write_reports(records, refs, entries, suite, out, {"command": "first"})
    (out / "leaderboard_ppo_curves.png").write_bytes(b"an older run's curves")
    before = _tree(out)
    records[0]["return"] += 1.0  # a new run with other numbers

    def boom(*args, **kwargs):  # after the tables and the paths figure are written
        raise RuntimeError("fault while drawing scores")

    monkeypatch.setattr(figures, "plot_scores", boom)
    with pytest.raises(RuntimeError, match="fault while drawing"):
        reports.write_reports(records, refs, entries, suite, out, {"command": "second"})
    assert _tree(out) == before
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no staging folder left
    monkeypatch.undo()
    reports.write_reports(records, refs, entries, suite, out, {"command": "second"})
    after = _tree(out)
    assert "second" in (out / "leaderboard.md").read_text()
    assert "leaderboard_ppo_curves.png" not in after  # the older run's figure is not kept
    assert after["reproduction.md"] == before["reproduction.md"]
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
