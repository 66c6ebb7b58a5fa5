"""J and iterations of the solver and the expert on fixed problems: a behaviour fingerprint.

``python benchmarks/solver_fingerprint.py --write results/solver_fingerprint.json`` records
them; ``--check results/solver_fingerprint.json`` solves again and compares (J to a relative
``--rtol``, default 1e-12; iterations and stop reasons exactly). A refactoring that claims
"behaviour unchanged" shows it with ``--check`` against the file written before it. The
committed file was recorded at the end of the issue-10 redesign and the issue-8 changes (the
wide expert search, obstacles on the path), which the redesign itself left unchanged.

Problems: Fig. 3's (both inertia conventions) from zero control with DDP and with the thesis's
iLQR, from the tuned warm start, the expert on each task's default instance, and the single
solve on two random instances of each task (seeds 0 and 1).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np


def problems() -> list[tuple[str, Any, Any, str, dict[str, Any]]]:
    """``(name, task, params, start, config overrides)``; start: ``zeros``/``tuned``/``expert``."""
    from arm_env.params import ArmParams
    from arm_env.tasks import TASK_NAMES, make_task, sample_task

    out = []
    for inertia in ("physical", "thesis"):
        p = ArmParams(inertia=inertia)
        t = make_task("reach_state", p)
        out.append((f"fig3-{inertia}-zeros-ddp", t, p, "zeros", {}))
        out.append((f"fig3-{inertia}-zeros-ilqr", t, p, "zeros", {"second_order": False}))
        out.append((f"fig3-{inertia}-tuned-ddp", t, p, "tuned", {}))
    p = ArmParams()
    for name in TASK_NAMES:
        out.append((f"{name}-default-expert", make_task(name, p), p, "expert", {}))
        for seed in (0, 1):
            t = sample_task(name, np.random.default_rng(seed), p)
            out.append((f"{name}-seed{seed}-zeros-ddp", t, p, "zeros", {}))
    return out


def fingerprint() -> dict[str, dict[str, Any]]:
    from arm_env.baselines.expert import solve_expert
    from arm_env.baselines.ilqr import ILQRConfig, solve
    from arm_env.baselines.warm_start import best_warm_start

    rows = {}
    for name, task, params, start, overrides in problems():
        config = ILQRConfig(**overrides)
        if start == "expert":
            sol = solve_expert(task, params)
        else:
            u0 = None if start == "zeros" else best_warm_start(task, params, recipe="tuned")[1]
            sol = solve(task, params, u0, config)
        rows[name] = {"J": float(sol.cost), "iterations": int(sol.iterations),
                      "stop_reason": str(sol.stop_reason)}
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, help="record the fingerprint in this JSON file")
    group.add_argument("--check", type=Path, help="compare with the fingerprint in this file")
    parser.add_argument("--rtol", type=float, default=1e-12, help="relative tolerance on J")
    args = parser.parse_args(argv)
    rows = fingerprint()
    if args.write:
        from arm_env.atomic import write_text

        write_text(args.write, json.dumps(rows, indent=1) + "\n")
        print(f"wrote {args.write}: {len(rows)} problems")
        return 0
    ref = json.loads(args.check.read_text())
    bad = 0
    for name, r in ref.items():
        new = rows.get(name)
        if new is None:
            print(f"MISSING {name}")
            bad += 1
            continue
        rel = abs(new["J"] - r["J"]) / max(abs(r["J"]), 1e-300)
        same = (rel <= args.rtol and new["iterations"] == r["iterations"]
                and new["stop_reason"] == r["stop_reason"])
        bad += not same
        print(f"{'ok  ' if same else 'DIFF'} {name:32s} J {r['J']:.15g} -> {new['J']:.15g} "
              f"(rel {rel:.1e}), iterations {r['iterations']} -> {new['iterations']}, "
              f"{r['stop_reason']} -> {new['stop_reason']}")
    print(f"{len(ref) - bad} of {len(ref)} problems unchanged (J to rtol {args.rtol:g})")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
