"""The leaderboard's reports: ``leaderboard.md`` (summary, per-track and detail tables, run
information), ``leaderboard.csv``, ``leaderboard.json`` and the figures of
:mod:`arm_env.train.figures`, written as one set by :func:`write_reports`.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import write_text
from arm_env.train import figures, metrics
from arm_env.train.common import write_json
from arm_env.train.evaluation import aggregate_policies, fill_scores, summarize
from arm_env.train.policies import PolicyEntry

REPORT_FILES = ("leaderboard.md", "leaderboard.csv", "leaderboard.json",
                "leaderboard_paths.png", "leaderboard_scores.png",
                "leaderboard_ppo_curves.png", "leaderboard_profile_nominal.png",
                "leaderboard_profile_motor_noise.png", "leaderboard_profile_disturbance.png")


def _run_lines(run: dict[str, Any]) -> list[str]:
    """The "Run" section: command, date, budgets and wall times."""
    lines = ["## Run", "", f"* Command: `{run.get('command', 'arm-rod leaderboard')}`",
             f"* Date: {run.get('date', '?')}; git commit `{run.get('git_commit')}`; "
             f"{run.get('cpus')} CPUs (torch 1 thread)"]
    tr = run.get("training", {})
    if "demos" in tr:
        d = tr["demos"]
        walls = {t: v["wall_s"] for t, v in d["tasks"].items()}
        reused = [t for t, v in d["tasks"].items() if v["reused"]]
        lines.append(f"* Demonstrations: {d['episodes_per_task']} multi-start iLQR expert "
                     f"episodes per task (seed {d['seed']}, random task instances, not the "
                     f"suite's), {sum(walls.values()):.0f} s"
                     + (f" (reused: {', '.join(reused)})" if reused else ""))
    if "bc" in tr:
        b = tr["bc"]
        wall = sum(v["wall_s"] for v in b["models"].values())
        lines.append(f"* BC: demo counts N = {', '.join(map(str, b['demo_counts']))} per task "
                     f"({'quick' if b['quick'] else 'default'} BCConfig), {len(b['models'])} "
                     f"models, {wall:.0f} s")
    if "ppo" in tr:
        q = tr["ppo"]
        per = ", ".join(f"{t} {v['timesteps']:,} ({v['wall_s']:.0f} s, "
                        f"{v['timesteps_per_s']:.0f}/s)" for t, v in q["tasks"].items())
        wall = sum(v["wall_s"] or 0 for v in q["tasks"].values())
        over = (f", --ppo-timesteps {q['timesteps_override']}"
                if q["timesteps_override"] is not None else "")
        lines.append(f"* PPO: `{Path(q['config']).name}`{over}{' (quick)' if q['quick'] else ''}"
                     f"; timesteps per task: {per}; {wall:.0f} s of training")
    if "wall_s" in tr:
        lines.append(f"* Wall time: training {tr['wall_s']:.0f} s, evaluation (references "
                     f"included) {run.get('evaluation_wall_s', float('nan')):.0f} s, total "
                     f"{run.get('total_wall_s', float('nan')):.0f} s "
                     f"({run.get('total_wall_s', float('nan')) / 60:.1f} min)")
    elif "total_wall_s" in run:
        lines.append(f"* Wall time: {run['total_wall_s']:.0f} s")
    return lines + [""]


def _markdown(rows: list[dict[str, Any]], entries: Sequence[PolicyEntry],
              suite: dict[str, Any], run: dict[str, Any] | None = None,
              aggregates: list[dict[str, Any]] | None = None) -> str:
    tracks = list(dict.fromkeys(r["track"] for r in rows))
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    policies = [e.name for e in entries]
    n_ep = len(suite["episodes"])
    lines = [f"# ArmHoldingRod leaderboard (suite v{suite['version']}"
             f"{', quick' if suite.get('quick') else ''})", "",
             f"{n_ep} task instances, dt = {suite['env']['dt']:g} s, "
             f"horizon {suite['env']['horizon']:g} s. "
             + (f"Suite note: {suite['note']}. " if suite.get("note") else "")
             + "Per episode: cost J = -return (3.5) and the cost ratio J / J*, J* being the "
             "instance's optimal cost (the wide multi-start iLQR expert; 1 = optimal). "
             "Aggregates over runs (training seeds) x episodes: the geometric median and the "
             "interquartile mean of log10(J / J*), back-transformed, and the success rate "
             f"(final gripper within the task's radius), each with a "
             f"{100 * metrics.DEFAULT_CONFIDENCE:.0f} % stratified bootstrap interval "
             f"({metrics.DEFAULT_N_BOOT} resamples, strata = tasks; "
             "arm_env.train.metrics). The mean normalized score (zero policy = 0, optimum = 1) "
             "is kept as a secondary column: the zero policy costs 10^3 to 10^5 times the "
             "optimum, so a score of 0.99 can still be a cost many times the optimal one. "
             "Under a perturbation the reference stays the nominal optimum, and a policy is "
             "charged only the effort it commanded, so a ratio slightly below 1 there is "
             "possible.", ""]
    if run:
        lines += _run_lines(run)
    aggs = aggregates if aggregates is not None else []

    def ci(a: dict[str, Any], key: str, scale: float = 1.0) -> str:
        lo_hi = a.get(f"{key}_ci") or (None, None)
        return metrics.format_interval(a.get(key), *lo_hi, scale=scale)

    for track in tracks:
        lines += [f"## {track}: J / J* and success (95 % CI)", "",
                  "| policy | median J/J* | IQM J/J* | success % | mean normalized score | "
                  "runs x episodes | J < J* |", "|---|---:|---:|---:|---:|---:|---:|"]
        for p in policies:
            a = next((a for a in aggs if a["track"] == track and a["policy"] == p), None)
            if a is None:
                continue
            lines.append(f"| {p} | {ci(a, 'median_ratio')} | {ci(a, 'iqm_ratio')} | "
                         f"{ci(a, 'success', 100.0)} | {a['normalized_score_mean']:.3f} | "
                         f"{a['n_runs']} x {a['n_episodes']} | {a['n_below_reference']} |")
        lines += ["", f"Performance profile: `leaderboard_profile_{track}.png`.", ""]

    by_key = {(r["track"], r["policy"], r["task"]): r for r in rows}

    def task_cell(p: str, track: str, t: str) -> str:
        r = by_key.get((track, p, t))
        if r is None:  # the policy has no model for this task
            return "-"
        return f"{metrics.format_interval(r['median_ratio'])} ({r['success_pct']:.0f} %)"

    for track in tracks:
        lines += [f"## Median J / J* (success %) per task, {track}", "",
                  "| policy | " + " | ".join(tasks) + " |",
                  "|---|" + "---:|" * len(tasks)]
        for p in policies:
            lines.append(f"| {p} | " + " | ".join(task_cell(p, track, t) for t in tasks)
                         + " |")
        lines.append("")
    for track in tracks:
        lines += [f"## Normalized score per task (secondary), {track}", "",
                  "| policy | " + " | ".join(tasks) + " | mean |",
                  "|---|" + "---:|" * (len(tasks) + 1)]
        for p in policies:
            vals = [by_key[(track, p, t)]["normalized_score"] if (track, p, t) in by_key
                    else np.nan for t in tasks]
            lines.append(f"| {p} | " + " | ".join(f"{v:.3f}" if np.isfinite(v) else "-"
                                                  for v in vals) +
                         f" | {np.nanmean(vals):.3f} |")
        lines.append("")
    lines += ["## Details", "", "| track | policy | task | return (mean ± std) | median J/J* | "
              "normalized | success % | cost gap % | wall s/episode |",
              "|---|---|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['track']} | {r['policy']} | {r['task']} | {r['return_mean']:.4g} "
                     f"± {r['return_std']:.3g} | {metrics.format_interval(r['median_ratio'])} | "
                     f"{r['normalized_score']:.3f} | "
                     f"{r['success_pct']:.0f} | {r['cost_gap_pct']:.3g} | "
                     f"{r['wall_s_per_episode']:.3f} |")
    lines += ["", "## Policies", ""] + [f"* **{e.name}**: {e.description}" for e in entries]
    return "\n".join(lines) + "\n"


def _csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()



def write_reports(records: list[dict[str, Any]], refs: dict[str, Any],
                  entries: Sequence[PolicyEntry], suite: dict[str, Any],
                  out: str | Path, run: dict[str, Any] | None = None,
                  work: str | Path | None = None) -> dict[str, Path]:
    """Write the Markdown, CSV and JSON tables and the figures to ``out`` as one set.

    Every file is rendered into a fresh hidden folder in ``out`` first; only when all are
    complete are they moved onto their names (one ``os.replace`` each) and a PPO-curve figure
    of an earlier run that this run does not draw is removed. A failure while rendering leaves
    the previous reports as they were (the hidden folder is removed). ``out`` may hold other
    files (``results/``): only :data:`REPORT_FILES` are touched.

    ``run`` (command, date, budgets, wall times) goes into the Markdown and the JSON; with a
    PPO row trained in ``work`` (``run["training"]["ppo"]``), its curves are drawn from there.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"output folder {out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=".leaderboard.new-", dir=out))
    try:
        fill_scores(records, refs)
        rows = summarize(records)
        aggs = aggregate_policies(records)
        paths = {
            "md": write_text(stage / "leaderboard.md", _markdown(rows, entries, suite, run,
                                                                   aggs)),
            "csv": write_text(stage / "leaderboard.csv", _csv(rows)),
            "json": write_json(stage / "leaderboard.json", {
                "suite_version": suite["version"], "quick": bool(suite.get("quick")),
                "env": suite["env"], "run": run or {}, "references": refs,
                "aggregates": aggs, "rows": rows,
                "episodes": [{k: v for k, v in r.items() if k != "path"} for r in records],
                "policies": {e.name: e.description for e in entries}}),
            "paths_png": figures.plot_paths(records, suite, stage / "leaderboard_paths.png",
                                            [e.name for e in entries]),
            "scores_png": figures.plot_scores(rows, entries, stage / "leaderboard_scores.png"),
        }
        for track in dict.fromkeys(r["track"] for r in records):
            paths[f"profile_{track}_png"] = figures.plot_profiles(
                records, [e.name for e in entries], track,
                stage / f"leaderboard_profile_{track}.png")
        ppo = (run or {}).get("training", {}).get("ppo")
        if work is not None and ppo:
            curves = figures.plot_ppo_curves(Path(work), list(ppo["tasks"]),
                                             stage / "leaderboard_ppo_curves.png")
            if curves is not None:
                paths["ppo_curves_png"] = curves
        for key, staged in paths.items():
            os.replace(staged, out / staged.name)
            paths[key] = out / staged.name
        written = {p.name for p in paths.values()}
        for name in REPORT_FILES:
            if name not in written and (out / name).is_file():
                (out / name).unlink()
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    return paths

