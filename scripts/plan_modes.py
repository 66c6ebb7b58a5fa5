"""Why imitation needs many plans: the expert's plans fall into modes. results/plan_modes.md.

``python scripts/plan_modes.py [--tasks reach_point reach_speed] [--record RECORD.json]``

The arm's joints have no limits, and the optimum of many instances winds a joint through
more than a turn, so the expert's plan is not a smooth function of the instance: nearby
instances can have plans in different *modes* (local optima the wide search ranked
differently). From the cached expert plans of ``arm-rod dagger``
(``results/models/dagger/plans/``), per task:

* the spread of the plans' final joint angles;
* modes: the labels of the mode-gated learner (:func:`arm_env.train.modes.mode_labels`:
  k-means on each plan's joint angles at every 10th step), their sizes and centres (the mean
  angle path of each mode);
* how well the instance parameters (the start angles and the goal vector: what the learner
  sees at ``t = 0``) predict the plan's controls on unseen instances: 5-fold
  cross-validated R^2 of a linear and of a quadratic least-squares fit over all plans, and of
  a quadratic fit per mode (the mode given); and how often the nearest other instance's plan
  differs from the plan by more than half its norm;
* with ``--record`` (a run record of ``arm-rod dagger`` with a model of the task): for each
  suite instance, the mode of its expert plan (nearest mode centre, and that distance) beside
  the model's ``J / J*`` and success, so that one sees where the learner fails.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import write_text
from arm_env.tasks import TASK_NAMES
from arm_env.train import dagger
from arm_env.train.modes import mode_centres, mode_labels, nearest_mode, path_signature
from arm_env.train.suite import load_suite, suite_params

MODES = 8
"""k of the k-means on the angle paths."""


def cv_r_squared(features: np.ndarray, y: np.ndarray, groups: np.ndarray | None = None,
                 folds: int = 5) -> float:
    """Out-of-sample R^2 of a least-squares fit of ``y`` on ``features`` (with a constant):
    ``folds``-fold cross-validation (instance ``i`` in fold ``i % folds``), the fit made per
    group when ``groups`` is given; a group too small to fit (fewer training rows than twice
    the features) predicts its training mean (the overall mean if it has no training row)."""
    groups = np.zeros(len(y), dtype=int) if groups is None else groups
    a = np.c_[np.ones(len(y)), features]
    fold = np.arange(len(y)) % folds
    pred = np.empty_like(y)
    for f in range(folds):
        test, train = fold == f, fold != f
        for g in np.unique(groups[test]):
            tr, te = train & (groups == g), test & (groups == g)
            if tr.sum() >= 2 * a.shape[1]:
                coef, *_ = np.linalg.lstsq(a[tr], y[tr], rcond=None)
                pred[te] = a[te] @ coef
            else:
                pred[te] = y[tr].mean(0) if tr.any() else y[train].mean(0)
    return 1.0 - float(((y - pred) ** 2).sum()) / float(((y - y.mean(0)) ** 2).sum())


def analyse(task: str, plans: Sequence[dagger.Plan]) -> dict[str, Any]:
    """The statistics of the module docstring for one task's plans."""
    params = np.array([np.concatenate([p.states[0][:3], p.task.goal()]) for p in plans])
    params = params[:, params.std(0) > 1e-12]
    z = (params - params.mean(0)) / params.std(0)
    iu = np.triu_indices(z.shape[1])
    quad = np.c_[z, (z[:, :, None] * z[:, None, :])[:, iu[0], iu[1]]]
    controls = np.array([p.controls.reshape(-1) for p in plans])
    states = np.stack([p.states for p in plans])
    labels, m = mode_labels(states, min(MODES, len(plans)), seed=0)
    centres = mode_centres(states, labels, m)
    own = np.sqrt(((path_signature(states) - centres[labels]) ** 2).sum(1))
    d2 = ((z[:, None] - z[None]) ** 2).sum(-1)
    np.fill_diagonal(d2, np.inf)
    nearest = d2.argmin(1)
    rel = np.linalg.norm(controls - controls[nearest], axis=1) / np.linalg.norm(controls, axis=1)
    final = np.array([p.states[-1, :3] for p in plans])
    return {"task": task, "plans": len(plans), "parameters": z.shape[1],
            "final_min": final.min(0), "final_max": final.max(0),
            "mode_sizes": sorted(np.bincount(labels, minlength=m).tolist(), reverse=True),
            "r2_linear": cv_r_squared(z, controls),
            "r2_quadratic": cv_r_squared(quad, controls),
            "r2_quadratic_modes": cv_r_squared(quad, controls, labels),
            "nn_far": float(np.mean(rel > 0.5)), "centres": centres,
            "sizes": np.bincount(labels, minlength=m), "own_distance": float(np.median(own))}


def suite_table(stats: dict[str, Any], record: Path) -> list[str]:
    """Rows ``instance | mode (size) | distance | final angles | J/J* | success`` for the
    suite instances of the record's first model with the most plans."""
    from arm_env.baselines.expert import solve_expert
    from arm_env.tasks import Task

    run = json.loads(record.read_text(encoding="utf-8"))
    rec = max(run["records"], key=lambda r: (r.get("expert_plans", 0), -r["median_ratio"]))
    suite = load_suite(run["suite"])
    params = suite_params(suite)
    eps = [ep for ep in suite["episodes"] if ep["task"]["name"] == stats["task"]]
    eps = eps[:len(rec["ratios"])]
    lines = [f"Model `{rec['model']}` ({rec['expert_plans']} plans; median J/J* "
             f"{rec['median_ratio']:.3g}, success {100 * rec['success_rate']:.0f} %) on the "
             f"suite's instances; mode = nearest mode centre of the instance's expert plan "
             f"(distance in rad, summed over the path signature; the plans' median "
             f"distance to their own mode's centre: {stats['own_distance']:.2f}).", "",
             "| instance | mode (plans in it) | distance | final angles (rad) | J/J* | success |",
             "|---|---|---|---|---|---|"]
    for ep, ratio, ok in zip(eps, rec["ratios"], rec["successes"]):
        sol = solve_expert(Task.from_dict(ep["task"], params), params)
        c, dist = nearest_mode(stats["centres"], sol.states)
        lines.append(f"| {ep['id']} | {c} ({stats['sizes'][c]}) | {dist:.2f} | "
                     f"{np.array2string(sol.states[-1, :3], precision=2)} | {ratio:.3g} | "
                     f"{'yes' if ok else 'no'} |")
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="+", choices=TASK_NAMES, default=list(TASK_NAMES))
    parser.add_argument("--cache", default="results/models/dagger/plans")
    parser.add_argument("--suite", default="train/eval_suite_v3.json")
    parser.add_argument("--record", type=Path, default=None,
                        help="an arm-rod dagger run record: its best model per suite instance")
    parser.add_argument("--plans", type=int, default=None,
                        help="use the first N cached plans of each task (default: all)")
    parser.add_argument("--out", default="results/plan_modes.md")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    params = suite_params(load_suite(args.suite))
    rows, extra = [], []
    for task in args.tasks:
        path = Path(args.cache) / f"{task}-dt{params.dt:g}.npz"
        if not path.is_file():
            print(f"{task}: no plan cache {path}; skipped (arm-rod dagger writes it)")
            continue
        with np.load(path, allow_pickle=False) as z:
            n = len(z["cost"]) if args.plans is None else min(args.plans, len(z["cost"]))
        stats = analyse(task, dagger.expert_plans(task, n, params, args.cache, progress=False))
        rows.append(stats)
        if args.record is not None and json.loads(args.record.read_text())["task"] == task:
            extra += ["", f"## {task}: where the learner fails", ""] + \
                suite_table(stats, args.record)
    lines = [
        "# The expert's plans fall into modes",
        "",
        f"`python scripts/plan_modes.py {' '.join(sys.argv[1:] if argv is None else argv)}`"
        .replace(" `", "`"),
        f"({time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{time.perf_counter() - t0:.0f} s); what it measures: the script's docstring. "
        f"Parameters = the instance's varying start angles and goal entries, standardized.",
        "",
        f"| task | plans | parameters | final angles min .. max (rad) | mode sizes (k = "
        f"{MODES}) | R^2 linear | R^2 quadratic | R^2 quadratic per mode | "
        f"nearest instance's plan > 50 % off |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in rows:
        spread = ", ".join(f"{a:.1f} .. {b:.1f}" for a, b in zip(s["final_min"],
                                                                  s["final_max"]))
        lines.append(f"| {s['task']} | {s['plans']} | {s['parameters']} | {spread} | "
                     f"{s['mode_sizes']} | {s['r2_linear']:.2f} | {s['r2_quadratic']:.2f} | "
                     f"{s['r2_quadratic_modes']:.2f} | {100 * s['nn_far']:.0f} % |")
    write_text(Path(args.out), "\n".join(lines + extra) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
