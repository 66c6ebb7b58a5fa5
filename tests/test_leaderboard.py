"""Tests of the leaderboard (train/leaderboard.py): the frozen suite, policy specs, quick run."""

from __future__ import annotations

import csv
import json
import sys
import textwrap

import numpy as np
import pytest

from arm_env.tasks import Task
from arm_env.train import evaluation, policies
from arm_env.train import leaderboard as lb
from arm_env.train import suite as suite_mod


def test_suite_is_frozen_and_round_trips() -> None:
    suite = suite_mod.load_suite()
    assert suite["version"] == 1 and len(suite["episodes"]) == 20
    regenerated = suite_mod.generate_suite()
    # The frozen file keeps the cost weights it was drawn with; the task defaults may move
    # since (obstacle_less's barrier weight did), so only the draws must regenerate.
    weights = ("w1", "w2", "w_final", "w_twist", "success_radius")

    def draws(episodes):
        return [{**ep, "task": {k: v for k, v in ep["task"].items() if k not in weights}}
                for ep in episodes]

    assert draws(regenerated["episodes"]) == draws(suite["episodes"])
    assert all(set(ep["task"]) >= set(weights) for ep in suite["episodes"])
    for ep in suite["episodes"]:
        assert Task.from_dict(ep["task"]).to_dict() == ep["task"]
    quick = suite_mod.load_suite(quick=True)
    assert [e["task"]["name"] for e in quick["episodes"]] == list(suite_mod.QUICK_TASKS)


def test_entry_point_policy(tmp_path, monkeypatch) -> None:
    (tmp_path / "my_policy.py").write_text(textwrap.dedent("""
        import numpy as np

        class Hold:
            def predict(self, obs, state=None, episode_start=None, deterministic=True):
                return np.zeros(3), state

        def make(env):
            return Hold()
        make.observation = "state"
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    entry = policies.entry_from_spec("mine", "my_policy:make")
    assert entry.observation == "state"
    suite = suite_mod.load_suite(quick=True)
    task = Task.from_dict(suite["episodes"][0]["task"])
    res = evaluation.run_episode(entry, task, 0, "nominal", suite["env"])
    zero = evaluation.run_episode(policies.builtin_entries()[0], task, 0, "nominal", suite["env"])
    assert res["return"] == pytest.approx(zero["return"]) and res["path"].shape == (101, 2)
    with pytest.raises(ValueError, match="entry point"):
        policies.entry_from_spec("bad", "no/such/file.pt")


def test_quick_leaderboard(tmp_path, monkeypatch) -> None:
    pytest.importorskip("arm_env.baselines.policy")
    pytest.importorskip("minari")
    pytest.importorskip("stable_baselines3")
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    out = tmp_path / "results"
    assert lb.main(["--quick", "--out", str(out), "--no-progress"]) == 0
    for name in ("leaderboard.md", "leaderboard.csv", "leaderboard.json",
                 "leaderboard_paths.png", "leaderboard_scores.png"):
        assert (out / name).exists(), name
    rows = list(csv.DictReader((out / "leaderboard.csv").open()))
    policies = {r["policy"] for r in rows}
    assert {"zero", "random", "ilqr-open", "ilqr-closed", "ilqr-receding", "bc-3",
            "ppo"} <= policies
    score = {(r["track"], r["policy"], r["task"]): float(r["normalized_score"]) for r in rows}
    for task in suite_mod.QUICK_TASKS:
        assert score[("nominal", "zero", task)] == pytest.approx(0.0, abs=1e-12)
        assert score[("nominal", "ilqr-open", task)] == pytest.approx(1.0, abs=1e-6)
        assert score[("nominal", "ilqr-closed", task)] == pytest.approx(1.0, abs=1e-6)
    data = json.loads((out / "leaderboard.json").read_text())
    assert data["quick"] and np.isfinite([r["return_mean"] for r in data["rows"]]).all()
    # the records to redraw from are JSON and arrays, not a pickle; a redraw reproduces the table
    assert (out / "models" / "records.npz").exists()
    assert not (out / "models" / "records.pkl").exists()
    table = (out / "leaderboard.csv").read_text()
    assert lb.main(["--redraw", "--out", str(out)]) == 0
    assert (out / "leaderboard.csv").read_text() == table


def test_cli_errors(tmp_path, capsys) -> None:
    assert lb.main(["--generate-suite", "--suite", str(suite_mod.SUITE_PATH)]) == 2
    assert lb.main(["--quick", "--no-train", "--policy", "oops", "--out", str(tmp_path),
                    "--no-progress"]) == 2
    assert "NAME=SPEC" in capsys.readouterr().err
    assert sys.modules["arm_env.train.leaderboard"] is lb
