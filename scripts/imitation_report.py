"""Report of the imitation runs (``arm-rod dagger``): results/imitation.md, .json and .png.

``python scripts/imitation_report.py [--runs results/models/dagger] [--out results/imitation]``

Reads the run records ``RUNS/<task>.json`` written by :func:`arm_env.train.dagger.run` (every
model's per-episode ``J / J*`` and success on the task's instances of the suite it names, with the
expert plans and labels it used and its wall time), and writes

* ``OUT.md``: per task and model the geometric median ``J / J*`` and the success rate, each
  with the 95 % interval of the stratified bootstrap of :func:`arm_env.train.metrics.
  aggregate` (over the models' seeds and the suite's instances), the expert plans and
  labels, and the wall time; and per method its best model pooled over the tasks;
* ``OUT.json``: the same numbers;
* ``OUT.png``: the curves, median ``J / J*`` (log) and success against the expert
  transitions each model learned from (BC: ``100 N`` plan steps; DAgger/DART: those of the
  initial plans plus one per label), one panel per task;
* ``OUT_gated.png``: the mode-gated learner alone against its expert plans, one line per
  fit length (``--steps``), seeds pooled.

Every file is written atomically.
"""

from __future__ import annotations

import argparse
import functools
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import write_text
from arm_env.tasks import TASK_NAMES
from arm_env.train import metrics
from arm_env.train.common import repo_path, save_figure, write_json
from arm_env.train.suite import SUITE_PATH, load_suite

REPO = Path(__file__).resolve().parents[1]

STEPS_PER_PLAN = 100
LABELS = {"bc": "BC", "bcs": "BC + Sobolev (gains)", "dart": "DART (+ Sobolev)",
          "dagger": "DAgger (+ Sobolev)", "mbcs": "BC + Sobolev, mode-gated",
          "mdagger": "DAgger, mode-gated"}
COLORS = {"bc": "#999999", "bcs": "#0072B2", "dart": "#E69F00", "dagger": "#D55E00",
          "mbcs": "#009E73", "mdagger": "#CC79A7"}
BC_LIKE = ("bc", "bcs", "mbcs")
"""Methods whose models are indexed by their number of plans N (the others by round)."""
VARIANT_MARKERS = ("s", "^", "v", "D", "P", "X", "*", "<", ">", "h", "p", "d")
OTHER_COLOR = "#000000"
"""The colour of a method outside :data:`COLORS`."""


def methods_of(rows: list[dict[str, Any]]) -> list[str]:
    """The methods of ``rows``: those of :data:`LABELS`, then variants (``--tag``)."""
    found = list(dict.fromkeys(r["method"] for r in rows))
    return [m for m in LABELS if m in found] + [m for m in found if m not in LABELS]


def label_of(method: str) -> str:
    base, _, tag = method.partition("-")
    return LABELS.get(method) or f"{LABELS.get(base, base)}, variant {tag}"


def style_of(method: str, methods: list[str]) -> tuple[str, str, str]:
    """Colour, marker and line style of a method's curve: the colour of its base method
    (:data:`COLORS`), a solid line with circles for the base method itself, and for each
    variant (``<base>-<tag>``) a dashed line with its own marker, so that variants of one
    method share a colour."""
    base = method.split("-")[0]
    color = COLORS.get(base, OTHER_COLOR)
    if method == base:
        return color, "o", "-"
    variants = [m for m in methods if m.split("-")[0] == base and m != base]
    return color, VARIANT_MARKERS[variants.index(method) % len(VARIANT_MARKERS)], "--"


def model_key(rec: dict[str, Any]) -> str:
    """``bc-50``, ``bcs-200``, ``mbcs-1000``, ``dagger-r3``, ``dart-r1``: the model, seeds
    pooled."""
    if rec["method"].split("-")[0] in BC_LIKE:
        return f"{rec['method']}-{rec['demos']}"
    return f"{rec['method']}-r{rec['round']}"


def load_runs(folders: list[Path]) -> dict[str, dict[str, Any]]:
    """The run record of every task found in ``folders`` (``<task>.json``, and variants
    ``<task>-<tag>.json``); a task's records from several folders (other seeds) are merged,
    a (model, seed) pair kept once."""
    runs: dict[str, dict[str, Any]] = {}
    for folder in folders:
        for task in TASK_NAMES:
            path = folder / f"{task}.json"
            if not path.is_file():
                continue
            run = json.loads(path.read_text())
            records = [{**r, "suite": run["suite"], "fit_steps": fit_steps(run)}
                       for r in run["records"]]
            # variants (``--tag``): their records join the task's, with their own methods;
            # a variant's initial BC(+Sobolev) model is the main run's: not repeated unless
            # the variant asked for it
            variants = []
            for extra in sorted(folder.glob(f"{task}-*.json")):
                var = json.loads(extra.read_text())
                asked = {m for c in [var["config"]] + [r["config"] for r in
                                                        var.get("later_runs", [])]
                         for m in c["methods"]}
                records += [{**r, "suite": var["suite"], "fit_steps": fit_steps(var)}
                            for r in var["records"]
                            if r["method"].split("-")[0] not in BC_LIKE
                            or r["method"].split("-")[0] in asked]
                variants += [{"tag": var["config"]["tag"], "config": c["config"],
                              "wall_s": c["wall_s"]}
                             for c in [var] + var.get("later_runs", [])]
            later = [{"config": c["config"], "wall_s": c["wall_s"]}
                     for c in run.get("later_runs", [])]  # reruns merged into the record
            if task not in runs:
                runs[task] = {**run, "records": [], "variants": [], "more_runs": later}
            else:
                runs[task]["more_runs"] += [{"config": run["config"],
                                             "wall_s": run["wall_s"]}] + later
            seen = {(model_key(r), r["seed"]) for r in runs[task]["records"]}
            runs[task]["records"] += [r for r in records
                                      if (model_key(r), r["seed"]) not in seen]
            runs[task]["variants"] += variants
    if not runs:
        raise FileNotFoundError(f"no run record <task>.json in {[str(f) for f in folders]}")
    return runs


def fit_steps(run: dict[str, Any]) -> int | None:
    """The Adam steps of a record file's fits (``--steps``), or None where its merged
    reruns used different ones."""
    steps = {c["config"]["steps"] for c in [run] + run.get("later_runs", [])}
    return steps.pop() if len(steps) == 1 else None


@functools.cache
def task_instances(suite_path: str, task: str) -> tuple[tuple[str, int | str], ...]:
    """The instances of ``task`` in a suite (task JSON, reset seed; suite order), then its
    ``env`` (dt, horizon)."""
    path = Path(suite_path)
    suite = load_suite(path if path.is_absolute() else REPO / path)
    return tuple((json.dumps(ep["task"], sort_keys=True), ep["seed"])
                 for ep in suite["episodes"] if ep["task"]["name"] == task) + (
        ("env", json.dumps(suite["env"], sort_keys=True)),)


def on_current_suite(suite_path: str, task: str) -> bool:
    """Whether a record scored on ``suite_path`` is comparable with the current suite
    (:data:`arm_env.train.suite.SUITE_PATH`): the same instances of ``task`` at the same dt
    (suite v3 kept v2's instances of the tasks without an obstacle)."""
    return task_instances(suite_path, task) == task_instances(str(SUITE_PATH), task)


def summarize(runs: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per task and model: seeds x instances aggregated with bootstrap intervals."""
    rows = []
    for task, run in runs.items():
        groups: dict[str, list[dict[str, Any]]] = {}
        for rec in run["records"]:
            groups.setdefault(f"{model_key(rec)}@{rec['suite']}", []).append(rec)
        for key, recs in groups.items():
            ratios = np.array([r["ratios"] for r in recs])
            succ = np.array([r["successes"] for r in recs])
            agg = metrics.aggregate(ratios, succ, rng=0)
            first = recs[0]
            is_bc = first["method"].split("-")[0] in BC_LIKE
            transitions = (STEPS_PER_PLAN * first["expert_plans"] if is_bc else int(np.mean([
                               r["transitions"] for r in recs])))
            rows.append({
                "task": task, "model": key.split("@")[0], "method": first["method"],
                "suite": Path(first["suite"]).name,
                "current": on_current_suite(first["suite"], task),
                "demos": first.get("demos"), "round": first.get("round"),
                "seeds": [r["seed"] for r in recs], "episodes": int(ratios.shape[1]),
                "median_ratio": agg["median_ratio"], "median_ratio_ci": agg["median_ratio_ci"],
                "iqm_ratio": agg["iqm_ratio"], "success": agg["success"],
                "success_ci": agg["success_ci"], "n_diverged": agg["n_diverged"],
                "fit_steps": first.get("fit_steps"),
                "expert_plans": int(np.mean([r["expert_plans"] for r in recs])),
                "expert_labels": int(np.mean([r["expert_labels"] for r in recs])),
                "transitions": transitions,
                "refused": int(np.mean([r.get("refused", 0) for r in recs])),
                "train_wall_s": float(np.mean([r["train_wall_s"] for r in recs])),
                "plan_solve_s": float(np.mean([
                    r.get("plan_solve_s", 0.0) for r in recs])),
                "ratios": ratios.tolist(), "success_matrix": succ.tolist()})
    return rows


def best_per_method(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per method the model of each task with the lowest median ``J / J*`` (the last
    round/largest ``N`` on ties), pooled over tasks: stratified bootstrap, strata = tasks."""
    out = []
    for method in methods_of(rows):
        picks = {}
        for r in rows:
            if r["method"] != method or not r["current"]:
                continue
            old = picks.get(r["task"])
            if old is None or r["median_ratio"] <= old["median_ratio"]:
                picks[r["task"]] = r
        if not picks:
            continue
        n_runs = min(len(p["ratios"]) for p in picks.values())
        ratios = np.concatenate([np.array(p["ratios"])[:n_runs] for p in picks.values()], 1)
        succ = np.concatenate([np.array(p["success_matrix"])[:n_runs]
                               for p in picks.values()], 1)
        strata = np.concatenate([[t] * len(p["ratios"][0]) for t, p in picks.items()])
        agg = metrics.aggregate(ratios, succ, strata, rng=0)
        out.append({"method": method, "models": {t: p["model"] for t, p in picks.items()},
                    **{k: agg[k] for k in ("median_ratio", "median_ratio_ci", "success",
                                           "success_ci", "n_episodes", "n_runs")}})
    return out


def fmt_ratio(row: dict[str, Any]) -> str:
    return metrics.format_interval(row["median_ratio"], *row["median_ratio_ci"])


def fmt_success(row: dict[str, Any]) -> str:
    return metrics.format_interval(row["success"], *row["success_ci"], scale=100)


def _style_axes(ax: Any, bx: Any, first: bool, xlabel: str) -> None:
    """A task column's axes: the targets (median 1.05, success 95 %) dashed, labels, grid."""
    ax.set_yscale("log")
    ax.axhline(1.05, color="k", lw=0.8, ls="--")
    bx.set_ylim(-3, 103)
    bx.axhline(95, color="k", lw=0.8, ls="--")
    bx.set_xlabel(xlabel)
    if first:
        ax.set_ylabel(f"median J / J* ({SUITE_PATH.name})")
        bx.set_ylabel("success %")
    ax.grid(True, which="both", alpha=0.3)
    bx.grid(True, alpha=0.3)


def _legend_handles(axes: Any) -> dict[str, Any]:
    """The distinct curves of the top row's panels, by label (first seen first)."""
    handles: dict[str, Any] = {}
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    return handles


def plot(rows: list[dict[str, Any]], path: Path) -> Path:
    """Median ``J / J*`` and success against the expert transitions, one column per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in rows if r["current"]]
    tasks = [t for t in TASK_NAMES if any(r["task"] == t for r in rows)]
    methods = methods_of(rows)
    fig, axes = plt.subplots(2, len(tasks), figsize=(3.6 * len(tasks), 8.0), dpi=110,
                             squeeze=False)
    try:
        for j, task in enumerate(tasks):
            ax, bx = axes[0, j], axes[1, j]
            for method in methods:
                label = label_of(method)
                color, marker, ls = style_of(method, methods)
                rs = [r for r in rows if r["task"] == task and r["method"] == method]
                if method.split("-")[0] in ("dart", "dagger"):
                    start = [r for r in rows if r["task"] == task and r["method"] == "bcs"
                             and r["expert_plans"] == max([x["expert_plans"] for x in rs],
                                                          default=-1)]
                    rs = start[:1] + sorted(rs, key=lambda r: r["round"])
                else:
                    rs = sorted(rs, key=lambda r: r["transitions"])
                if not rs:
                    continue
                x = np.array([r["transitions"] for r in rs])
                med = np.array([r["median_ratio"] for r in rs])
                lo = np.array([r["median_ratio_ci"][0] for r in rs])
                hi = np.array([r["median_ratio_ci"][1] for r in rs])
                ax.plot(x, med, marker=marker, ls=ls, color=color, label=label, ms=4)
                ax.fill_between(x, lo, hi, color=color, alpha=0.15, lw=0)
                s = 100 * np.array([r["success"] for r in rs])
                slo = 100 * np.array([r["success_ci"][0] for r in rs])
                shi = 100 * np.array([r["success_ci"][1] for r in rs])
                bx.plot(x, s, marker=marker, ls=ls, color=color, ms=4)
                bx.fill_between(x, slo, shi, color=color, alpha=0.15, lw=0)
            ax.set_xscale("log")
            ax.set_title(task)
            bx.set_xscale("log")
            _style_axes(ax, bx, j == 0, "expert-labelled transitions")
        handles = _legend_handles(axes)
        ncol = min(len(handles), 4)
        rows = -(-len(handles) // ncol)
        fig.legend(list(handles.values()), list(handles), loc="lower center",
                   ncol=ncol, fontsize=8, frameon=False)
        fig.suptitle(f"Imitation of the iLQR expert on {SUITE_PATH.name} (nominal track): median "
                     "J/J* and success, 95 % bootstrap bands; dashed: the issue's targets",
                     fontsize=10)
        fig.tight_layout(rect=(0, 0.035 * rows + 0.02, 1, 1))
        return save_figure(fig, path)
    finally:
        plt.close(fig)


FIT_COLORS = ("#56B4E9", "#009E73", "#004D40", "#CC79A7")
"""Colours of the gated figure's fit lengths, shortest first."""


def plot_gated(rows: list[dict[str, Any]], path: Path) -> Path | None:
    """The mode-gated learner alone: median ``J / J*`` and success against its expert
    plans, one line per fit length (Adam steps), seeds pooled (their count beside each
    point), 95 % bootstrap intervals as bars; None where no mode-gated model was run."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FixedLocator, FormatStrFormatter, FuncFormatter, NullLocator

    rows = [r for r in rows if r["current"] and r["method"].split("-")[0] == "mbcs"
            and r["fit_steps"] is not None]
    if not rows:
        return None
    tasks = [t for t in TASK_NAMES if any(r["task"] == t for r in rows)]
    fits = sorted({r["fit_steps"] for r in rows})
    fig, axes = plt.subplots(2, len(tasks), figsize=(3.4 * len(tasks), 6.2), dpi=110,
                             squeeze=False)
    try:
        for j, task in enumerate(tasks):
            ax, bx = axes[0, j], axes[1, j]
            for k, steps in enumerate(fits):
                # per number of plans the variant with the most seeds (then the lowest median)
                best: dict[int, dict[str, Any]] = {}
                for r in rows:
                    if r["task"] != task or r["fit_steps"] != steps:
                        continue
                    old = best.get(r["expert_plans"])
                    if old is None or (len(r["seeds"]), -r["median_ratio"]) > (
                            len(old["seeds"]), -old["median_ratio"]):
                        best[r["expert_plans"]] = r
                if not best:
                    continue
                rs = [best[n] for n in sorted(best)]
                color = FIT_COLORS[k % len(FIT_COLORS)]
                x = np.array([r["expert_plans"] for r in rs], float)
                med = np.array([r["median_ratio"] for r in rs])
                err = np.abs(np.array([r["median_ratio_ci"] for r in rs]).T - med)
                ax.errorbar(x, med, yerr=err, marker="o", ms=4, color=color, capsize=2,
                            label=f"{steps:,} Adam steps".replace(",", " "))
                s = 100 * np.array([r["success"] for r in rs])
                serr = np.abs(100 * np.array([r["success_ci"] for r in rs]).T - s)
                bx.errorbar(x, s, yerr=serr, marker="o", ms=4, color=color, capsize=2)
                for xi, yi, si, r in zip(x, med, s, rs):
                    if len(r["seeds"]) > 1:
                        ax.annotate(f"x{len(r['seeds'])}", (xi, yi), fontsize=7,
                                    xytext=(3, 3), textcoords="offset points", color=color)
                        bx.annotate(f"x{len(r['seeds'])}", (xi, si), fontsize=7,
                                    xytext=(3, -9), textcoords="offset points", color=color)
            plans = sorted({r["expert_plans"] for r in rows if r["task"] == task})
            for a in (ax, bx):
                a.set_xscale("log")
                a.set_xlim(plans[0] / 1.6, plans[-1] * 1.6)
                a.xaxis.set_major_locator(FixedLocator(plans))
                a.xaxis.set_major_formatter(FormatStrFormatter("%d"))
                a.xaxis.set_minor_locator(NullLocator())
            _style_axes(ax, bx, j == 0, "expert plans (training instances)")
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(FuncFormatter(  # labelled where few decades
                lambda v, _, a=ax: f"{v:g}" if a.get_ylim()[1] / a.get_ylim()[0] < 3 else ""))
            ax.set_title(task)
        handles = _legend_handles(axes)
        order = sorted(handles, key=lambda lab: int(lab.split(" Adam")[0].replace(" ", "")))
        fig.legend([handles[lab] for lab in order], order, loc="lower center",
                   ncol=len(handles), fontsize=8, frameon=False)
        fig.suptitle("Mode-gated BC + Sobolev against its expert plans, per fit length "
                     "(batch 512); xN: N seeds pooled; bars: 95 % bootstrap; dashed: the "
                     "targets", fontsize=10)
        fig.tight_layout(rect=(0, 0.05, 1, 1))
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def run_command(task: str, cfg: dict[str, Any]) -> str:
    """The ``arm-rod dagger`` command line of a run, from its recorded config (the flags
    whose values differ from the defaults of :class:`arm_env.train.dagger.ImitationConfig`)."""
    import dataclasses

    from arm_env.train.dagger import _FIELDS, ImitationConfig

    base = json.loads(json.dumps(dataclasses.asdict(ImitationConfig()),
                                 default=lambda o: list(o)))
    flags = [f"--task {task}"]
    booleans = ("expert_norm", "grow_steps", "gate_relabel")
    where = ("tag", "eval_episodes", "out", "cache", "backend", "workers", "address")
    for key in (k for k in _FIELDS if k not in booleans + where):  # the CLI's settings
        if key in cfg and cfg[key] != base.get(key):
            v = cfg[key]
            flags.append(f"--{key.replace('_', '-')} "
                         + (" ".join(map(str, v)) if isinstance(v, list) else f"{v:g}"
                            if isinstance(v, float) else str(v)))
    flags += [f"--{k.replace('_', '-')}" for k in booleans if cfg.get(k)]
    if cfg.get("tag"):
        flags.append(f"--tag {cfg['tag']}")
    return "arm-rod dagger " + " ".join(flags)


def markdown(runs: dict[str, dict[str, Any]], rows: list[dict[str, Any]],
             best: list[dict[str, Any]], png: Path, command: str,
             gated: Path | None = None) -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    lines = [
        "# Imitation of the expert: BC over N, BC + Sobolev, mode-gated BC, DART and DAgger",
        "",
        f"`{command}` from the run records of `arm-rod dagger` (commands below); "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, commit {commit}. "
        "What the learner predicts, the labeller and what failed: "
        "[docs/imitation.md](../docs/imitation.md).",
        "",
        f"![curves]({png.name})",
        "",
        *([f"The mode-gated learner alone, per fit length: ![mode-gated]({gated.name})", ""]
          if gated is not None else []),
        "Evaluation: each model on the task's instances of the suite its run names (column "
        f"`suite`; `J*` stored), nominal track, through the leaderboard's `run_episode`. The "
        f"current suite is `train/{SUITE_PATH.name}`; a model scored on another suite counts "
        "only where that suite's instances of the task are the current ones (suite v3 kept "
        "v2's instances of the three tasks without an obstacle, and drew new obstacles): the "
        "others (`current` = no) are listed per task but left out of the pooled table and "
        "the figure. Median = geometric median of `J / J*`, success = final gripper within "
        "5 cm; `[lo, hi]`: 95 % stratified bootstrap over seeds x instances "
        "(`train/metrics.py`). Target of issue 9: median <= 1.05 and success >= 95 % on "
        "every task.",
        "",
        "## Best model per method, pooled over the tasks run",
        "",
        "Per method and task the model (round or N) with the lowest median, chosen on these "
        "very instances (so optimistic), pooled over the tasks where the method ran "
        "(stratified bootstrap, strata = tasks); the tasks differ between rows, so compare "
        "rows per task below.",
        "",
        "| method | median J/J* | success % | episodes x seeds | models |",
        "|---|---|---|---|---|",
    ]
    for b in best:
        lines.append(f"| {label_of(b['method'])} | {fmt_ratio(b)} | {fmt_success(b)} | "
                     f"{b['n_episodes']} x {b['n_runs']} | "
                     f"{', '.join(f'{t}: {m}' for t, m in b['models'].items())} |")
    lines += ["", "## Per task and model", ""]
    for task, run in runs.items():
        cfg = run["config"]
        lines += [f"### {task}", "",
                  f"Command: `{run_command(task, cfg)}`; "
                  f"pool {cfg['pool']} expert plans (wide search, "
                  f"{run['expert_plan_solve_s']:.0f} s of solves, cached), MLP "
                  f"{cfg['hidden']}, {cfg['steps']} Adam steps per fit, Sobolev weight "
                  f"{cfg['gain_weight']}, DAgger beta_r = {cfg['beta_decay']}^r, "
                  f"{cfg['episodes']} labelled episodes per round, seeds {cfg['seeds']}; "
                  f"run wall time {run['wall_s']:.0f} s on a shared 2-core CPU."] + [
                  f"Variant `{v['tag']}`: `{run_command(task, v['config'])}` "
                  f"({v['wall_s']:.0f} s)." for v in run.get("variants", [])] + [
                  f"More runs (merged): `{run_command(task, m['config'])} --out ...` "
                  f"({m['wall_s']:.0f} s)."
                  for m in run.get("more_runs", [])] + ["",
                  "| model | suite | current | median J/J* | success % | expert plans | "
                  "expert labels | transitions | refused | train wall s |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in [r for r in rows if r["task"] == task]:
            lines.append(f"| {r['model']} | {r['suite']} | "
                         f"{'yes' if r['current'] else 'no'} | {fmt_ratio(r)} | {fmt_success(r)} | "
                         f"{r['expert_plans']} | {r['expert_labels']} | {r['transitions']} | "
                         f"{r['refused']} | {r['train_wall_s']:.0f} |")
        lines.append("")
    lines += ["Columns: expert plans = `solve_expert` plans of training instances the model "
              "saw (BC: its N demonstrations); expert labels = re-solves of the remaining "
              "horizon from visited states (`train/labeller.py`); transitions = the "
              "training set's size; refused = visited states the labeller refused (beyond "
              "recovery); train wall s = the cumulative wall time of the method up to that "
              "model (fits, labelling, evaluations), excluding the expert plans, under a "
              "varying machine load. Model files: `results/models/dagger/<task>/<model>-s"
              "<seed>.pt` (BC format: `arm-rod leaderboard --policy NAME@TASK=FILE`); the "
              "best of each method per task are committed, the commands regenerate the "
              "others.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", default=["results/models/dagger"],
                        help="folders of the run records, merged (default %(default)s)")
    parser.add_argument("--out", default="results/imitation",
                        help="output stem (default %(default)s)")
    args = parser.parse_args(argv)
    try:
        runs = load_runs([Path(f) for f in args.runs])
    except FileNotFoundError as exc:
        print(f"imitation_report: error: {exc}", file=sys.stderr)
        return 2
    rows = summarize(runs)
    best = best_per_method(rows)
    out = Path(args.out)
    png = plot(rows, out.with_suffix(".png"))
    gated = plot_gated(rows, out.with_name(out.name + "_gated.png"))
    command = "python scripts/imitation_report.py" + (
        f" --runs {' '.join(args.runs)}" if args.runs != ["results/models/dagger"] else "") + (
        f" --out {args.out}" if args.out != "results/imitation" else "")
    write_text(out.with_suffix(".md"), markdown(runs, rows, best, png, command, gated))
    write_json(out.with_suffix(".json"), {
        "command": command, "runs": {t: {k: v for k, v in r.items() if k != "records"}
                                     for t, r in runs.items()},
        "best": best, "models": [{k: v for k, v in r.items() if k not in (
            "ratios", "success_matrix")} for r in rows]})
    print(f"wrote {repo_path(out.with_suffix('.md'))}, .json, .png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
