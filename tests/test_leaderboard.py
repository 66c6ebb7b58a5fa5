"""Tests of the leaderboard (train/leaderboard.py): the frozen suite, policy specs, quick run."""

from __future__ import annotations

import argparse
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
    suite = suite_mod.load_suite(suite_mod.SUITE_V1_PATH)
    assert suite["version"] == 1 and len(suite["episodes"]) == 20
    regenerated = suite_mod.generate_suite(1)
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
    quick = suite_mod.load_suite(suite_mod.SUITE_V1_PATH, quick=True)
    assert [e["task"]["name"] for e in quick["episodes"]] == list(suite_mod.QUICK_TASKS)


def assert_same_draw(a: dict, b: dict) -> None:
    """The same instance: id, seed and every task field equal, except the obstacle circle,
    equal to 1e-12 relative. The obstacle placement runs through numpy routines whose
    SIMD-dispatched kernels round differently on different CPUs (measured: up to 4e-15
    relative between the machine that wrote suite v3 and an AMD EPYC); the suite stores its
    instances, so the benchmark does not depend on those last bits."""
    assert a["id"] == b["id"] and a["seed"] == b["seed"]
    ta, tb = dict(a["task"]), dict(b["task"])
    oa, ob = ta.pop("obstacle", None), tb.pop("obstacle", None)
    assert ta == tb, a["id"]
    assert (oa is None) == (ob is None), a["id"]
    if oa is not None:
        np.testing.assert_allclose(oa, ob, rtol=1e-12, atol=0, err_msg=a["id"])


@pytest.mark.parametrize("version", [2, 3])
def test_suite_regenerates_with_references(version) -> None:
    """Suites v2 and v3 (the default): their draws regenerate, every instance stores a J* and
    a zero-policy cost (not re-solved here: slow), and their seeds are not training seeds."""
    from arm_env.tasks import TASK_NAMES
    from arm_env.train.common import episode_seed

    assert suite_mod.SUITE_PATH == suite_mod.SUITE_V3_PATH
    path = {2: suite_mod.SUITE_V2_PATH, 3: suite_mod.SUITE_V3_PATH}[version]
    suite = suite_mod.load_suite(path)
    assert suite["version"] == version
    assert suite["placement"] == suite_mod.SUITE_PLACEMENT[version]
    per_task = suite["per_task"]
    assert len(suite["episodes"]) == per_task * len(TASK_NAMES)
    regenerated = suite_mod.generate_suite(version, per_task)
    stored = [{k: ep[k] for k in ("id", "task", "seed")} for ep in suite["episodes"]]
    assert len(stored) == len(regenerated["episodes"])
    for a, b in zip(stored, regenerated["episodes"], strict=True):
        assert_same_draw(a, b)
    # The full 20-per-task suite starts with the same draws (a reduced file is its prefix).
    full = {ep["id"]: ep for ep in suite_mod.generate_suite(version)["episodes"]}
    for ep in stored:
        assert_same_draw(full[ep["id"]], ep)
    assert suite_mod.has_references(suite)
    for ep in suite["episodes"]:
        assert 0 < ep["optimal_cost"] < ep["zero_cost"]
        # the best known J*: the expert's, or an independent optimizer's lower one
        assert ep["optimal_source"] == "expert" or ep["optimal_cost"] < ep["expert_cost"]
        assert Task.from_dict(ep["task"]).to_dict() == ep["task"]
    refs = evaluation.references(suite)
    assert all(r["source"] == "suite" for r in refs.values())
    # The quick view (other tasks' budgets, a smoke test): its references are solved there.
    quick = suite_mod.load_suite(path, quick=True)
    assert not suite_mod.has_references(quick)
    # Disjoint from training: no suite reset seed is a demonstration reset seed of training
    # seeds 0-9 (demos seed s + 1, 1000 episodes each).
    demo_seeds = {episode_seed(s + 1, i) for s in range(10) for i in range(1000)}
    assert not demo_seeds & {ep["seed"] for ep in suite["episodes"]}
    assert min(suite_mod.SUITE_SEEDS.values()) > 10**6


def test_suite_v3_carries_v2_references_of_identical_instances() -> None:
    """v3 is v2 with other obstacles: the 60 instances without one are v2's (same task and
    reset seed) with v2's verified references; every obstacle instance is new."""
    v2 = {ep["id"]: ep for ep in suite_mod.load_suite(suite_mod.SUITE_V2_PATH)["episodes"]}
    v3 = suite_mod.load_suite(suite_mod.SUITE_V3_PATH)
    carried = set(v3["carried_from"]["ids"])
    assert v3["carried_from"]["version"] == 2 and len(carried) == 60
    for ep in v3["episodes"]:
        old = v2[ep["id"]]
        if ep["task"]["name"] in ("obstacle", "obstacle_less"):
            assert ep["id"] not in carried and ep["task"] != old["task"]
            continue
        assert ep["id"] in carried and (ep["task"], ep["seed"]) == (old["task"], old["seed"])
        assert all(ep.get(k) == old.get(k) for k in suite_mod.CARRIED_KEYS)
    # carry_references copies only what matches, and nothing at another dt
    fresh = suite_mod.generate_suite(3, 2)
    assert len(suite_mod.carry_references(fresh, suite_mod.load_suite(
        suite_mod.SUITE_V2_PATH))) == 6
    other_dt = suite_mod.generate_suite(3, 2)
    other_dt["env"] = {**other_dt["env"], "dt": 1e-3}
    assert suite_mod.carry_references(other_dt, suite_mod.load_suite(
        suite_mod.SUITE_V2_PATH)) == []


def test_load_suite_rejects_bad_references(tmp_path) -> None:
    suite = suite_mod.generate_suite(2, 1)
    suite["episodes"][0]["optimal_cost"] = -1.0
    path = tmp_path / "suite.json"
    path.write_text(json.dumps(suite))
    with pytest.raises(ValueError, match="optimal_cost"):
        suite_mod.load_suite(path)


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


def test_repeated_policy_names_are_runs_of_one_row(tmp_path, monkeypatch) -> None:
    """``--policy NAME=...`` given k times is one row of k runs (training seeds): its
    episodes carry the run index and the aggregate is over runs x episodes."""
    (tmp_path / "hold_policy.py").write_text(textwrap.dedent("""
        import numpy as np

        class Hold:
            def __init__(self, value):
                self.value = value

            def predict(self, obs, state=None, episode_start=None, deterministic=True):
                return np.full(3, self.value), state

        def small(env):
            return Hold(1.0)

        def other(env):
            return Hold(-1.0)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "results"
    assert lb.main(["--quick", "--no-train", "--tracks", "nominal", "--no-progress",
                    "--policy", "hold=hold_policy:small", "--policy", "hold=hold_policy:other",
                    "--out", str(out)]) == 0
    data = json.loads((out / "leaderboard.json").read_text())
    n = len(suite_mod.load_suite(quick=True)["episodes"])
    eps = [e for e in data["episodes"] if e["policy"] == "hold"]
    assert len(eps) == 2 * n and sorted({e["run"] for e in eps}) == [0, 1]
    by_run = {r: [e["cost"] for e in eps if e["run"] == r] for r in (0, 1)}
    assert by_run[0] != by_run[1]  # two different policies were evaluated
    agg = {(a["track"], a["policy"]): a for a in data["aggregates"]}[("nominal", "hold")]
    assert (agg["n_runs"], agg["n_episodes"]) == (2, n)
    assert "2 runs" in data["policies"]["hold"]
    # per-task models: NAME@TASK; a row with models for some tasks plays only those
    assert lb.main(["--quick", "--no-train", "--tracks", "nominal", "--no-progress",
                    "--policy", "mix@reach_point=hold_policy:small",
                    "--policy", "mix@reach_point=hold_policy:other",
                    "--out", str(out)]) == 0
    data = json.loads((out / "leaderboard.json").read_text())
    eps = [e for e in data["episodes"] if e["policy"] == "mix"]
    assert {e["task"] for e in eps} == {"reach_point"} and len(eps) == 2
    parse = lb.add_arguments(argparse.ArgumentParser()).parse_args
    bad = {"several runs": ["--policy", "a=hold_policy:small", "--policy",
                            "a=hold_policy:other", "--vecnormalize", "a=x.pkl"],
           "unknown task": ["--policy", "a@nope=hold_policy:small"],
           "same number of runs": ["--policy", "a@reach_point=hold_policy:small",
                                   "--policy", "a@obstacle=hold_policy:small",
                                   "--policy", "a@obstacle=hold_policy:other"],
           "not both": ["--policy", "a=hold_policy:small",
                        "--policy", "a@obstacle=hold_policy:small"]}
    for message, argv in bad.items():
        with pytest.raises(ValueError, match=message):
            lb._extra_entries(parse(argv), [])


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
    # the new metrics: J / J* per episode, aggregates with intervals, performance profiles
    for ep in data["episodes"]:
        assert ep["cost_ratio"] == pytest.approx(ep["cost"] / ep["optimal_cost"])
        if ep["track"] == "nominal" and ep["policy"].startswith("ilqr-"):
            assert ep["cost_ratio"] == pytest.approx(1.0, abs=1e-6)
    agg = {(a["track"], a["policy"]): a for a in data["aggregates"]}
    a = agg[("nominal", "ilqr-open")]
    assert a["median_ratio"] == pytest.approx(1.0, abs=1e-6) and len(a["median_ratio_ci"]) == 2
    assert agg[("nominal", "zero")]["iqm_ratio"] > 100
    assert a["success_ci"][0] <= a["success"] <= a["success_ci"][1]
    md = (out / "leaderboard.md").read_text()
    assert "median J/J*" in md
    # per task: the median J / J* and the success rate of each policy (issue 9)
    section = md.split("## Median J / J* (success %) per task, nominal")[1].split("##")[0]
    ilqr = next(line for line in section.splitlines() if line.startswith("| ilqr-open |"))
    assert ilqr.count("(100 %)") == len(suite_mod.QUICK_TASKS)
    for track in ("nominal", "motor_noise", "disturbance"):
        assert (out / f"leaderboard_profile_{track}.png").exists()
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
    assert "NAME=MODEL" in capsys.readouterr().err
    assert sys.modules["arm_env.train.leaderboard"] is lb


def test_store_lower_optimum_only_lowers() -> None:
    """A J* is replaced only by a lower J (beyond the tolerance); the expert's J is kept once,
    and a later, higher or equal J (a rerun of a check) changes nothing."""
    suite = {"episodes": [{"id": "a", "optimal_cost": 10.0, "optimal_source": "expert"},
                          {"id": "b", "optimal_cost": 5.0, "optimal_source": "expert"}]}
    assert suite_mod.store_lower_optimum(suite, {"a": (9.0, "ipopt:x"),
                                                 "b": (5.0 - 1e-7, "lbfgs:y")}) == ["a"]
    a, b = suite["episodes"]
    assert (a["optimal_cost"], a["optimal_source"], a["expert_cost"]) == (9.0, "ipopt:x", 10.0)
    assert b == {"id": "b", "optimal_cost": 5.0, "optimal_source": "expert"}
    assert suite_mod.store_lower_optimum(suite, {"a": (9.5, "expert")}) == []
    assert suite_mod.store_lower_optimum(suite, {"a": (8.0, "z"), "b": (np.nan, "w")}) == ["a"]
    assert (a["optimal_cost"], a["optimal_source"], a["expert_cost"]) == (8.0, "z", 10.0)
    assert "optimal_source" in suite["references"]
