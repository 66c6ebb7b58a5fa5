"""scripts/imitation_report.py: the report of `arm-rod dagger`'s run records, with the fit
length of each model and the mode-gated figure per fit length."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("torch")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "imitation_report.py"


def _load():
    spec = importlib.util.spec_from_file_location("imitation_report", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _config(**kw):
    from arm_env.train.dagger import ImitationConfig

    cfg = json.loads(json.dumps(dataclasses.asdict(ImitationConfig()), default=list))
    return {**cfg, "task": "reach_point", **kw}


def _record(method, demos, seed, ratios, successes):
    return {"task": "reach_point", "method": method, "seed": seed, "demos": demos,
            "expert_plans": demos, "expert_labels": 0, "transitions": 100 * demos,
            "train_wall_s": 1.0, "ratios": ratios, "successes": successes}


def _run(config, records, later=()):
    from arm_env.train.suite import SUITE_PATH

    return {"task": "reach_point", "config": config, "suite": f"train/{SUITE_PATH.name}",
            "eval_episodes": None, "expert_plan_solve_s": 1.0, "wall_s": 2.0,
            "records": records, "later_runs": list(later)}


def test_report_carries_fit_length_and_draws_gated_figure(tmp_path):
    mod = _load()
    runs = tmp_path / "runs"
    runs.mkdir()
    short = [1.5, 2.0, 1.2, 3.0]
    long_ = [1.01, 1.02, 1.0, 1.1]
    (runs / "reach_point.json").write_text(json.dumps(_run(
        _config(methods=["mbcs"], demos=[100], steps=30000, seeds=[0]),
        [_record("mbcs", 100, 0, short, [False, False, True, False])])))
    (runs / "reach_point-L.json").write_text(json.dumps(_run(
        _config(methods=["mbcs"], demos=[100], steps=100000, seeds=[0], tag="L"),
        [_record("mbcs-L", 100, s, long_, [True] * 4) for s in (0, 1)],
        later=[{"config": _config(methods=["mbcs"], steps=100000, seeds=[1], tag="L"),
                "wall_s": 1.0}])))
    # a variant whose merged reruns fitted for other lengths: no single fit length
    (runs / "reach_point-M.json").write_text(json.dumps(_run(
        _config(methods=["mbcs"], demos=[100], steps=100000, seeds=[0], tag="M"),
        [_record("mbcs-M", 100, 0, long_, [True] * 4)],
        later=[{"config": _config(methods=["mbcs"], steps=5000, seeds=[1], tag="M"),
                "wall_s": 1.0}])))
    out = tmp_path / "report" / "imitation"
    out.parent.mkdir()
    assert mod.main(["--runs", str(runs), "--out", str(out)]) == 0
    models = {m["model"]: m for m in json.loads(out.with_suffix(".json").read_text())["models"]}
    assert models["mbcs-100"]["fit_steps"] == 30000
    assert models["mbcs-L-100"]["fit_steps"] == 100000
    assert models["mbcs-L-100"]["seeds"] == [0, 1]
    assert models["mbcs-M-100"]["fit_steps"] is None
    assert models["mbcs-100"]["median_ratio"] > models["mbcs-L-100"]["median_ratio"]
    gated = out.with_name("imitation_gated.png")
    assert gated.stat().st_size > 1000
    assert "imitation_gated.png" in out.with_suffix(".md").read_text()


def test_gated_figure_skipped_without_gated_models(tmp_path):
    mod = _load()
    rows = [{"current": True, "method": "bcs", "fit_steps": 30000}]
    assert mod.plot_gated(rows, tmp_path / "g.png") is None
    assert not (tmp_path / "g.png").exists()
