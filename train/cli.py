"""``arm-rod``: the project's command line (the application layer).

``arm-rod main`` runs the main job (environment demo, thesis reproduction, quick leaderboard);
each other subcommand forwards its arguments to one module's ``main(argv)``. A file-system
fault (a missing input, a read-only or full output folder, an output path that is a file)
ends the command with one line naming the path and exit status 1, not a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from collections.abc import Sequence

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("arm_env.train.demo", "run a random, the zero and the iLQR policy; save frames"),
    "reproduce": ("arm_env.baselines.reproduce", "reproduce the thesis figures 2-9"),
    "demos": ("arm_env.train.demos", "generate expert demonstrations (Minari dataset)"),
    "bc": ("arm_env.train.bc", "behaviour cloning on a demonstration dataset"),
    "dagger": ("arm_env.train.dagger", "imitation: BC over N demos, DART and DAgger"),
    "ppo": ("arm_env.train.ppo", "train PPO (stable-baselines3)"),
    "leaderboard": ("arm_env.train.leaderboard", "evaluate policies on the frozen suite"),
    "grid": ("arm_env.train.grid", "RL baselines: algorithms x ids x seeds on Ray (or serial)"),
}


def describe_os_error(exc: OSError) -> str:
    """One line for a file-system fault: what went wrong and on which path."""
    what = exc.strerror or str(exc) or type(exc).__name__
    paths = [p for p in (exc.filename, getattr(exc, "filename2", None)) if p is not None]
    return f"{what}: {' -> '.join(repr(os.fspath(p)) for p in paths)}" if paths else what


def _run(command: str, argv: Sequence[str]) -> int:
    module = importlib.import_module(COMMANDS[command][0])
    try:
        return int(module.main(list(argv)) or 0)
    except OSError as exc:
        print(f"arm-rod {command}: error: {describe_os_error(exc)}", file=sys.stderr)
        return 1


def run_main_job(quick: bool, out: str | None = None) -> int:
    """Environment demo, thesis reproduction and a quick leaderboard, in that order.

    ``arm-rod main`` writes the demo and the reproduction to ``out`` (default ``results/``,
    where they are committed: they hold no date or run time, so unchanged code rewrites them
    unchanged) and the quick leaderboard, with its date and wall times, to ``out/quick/``
    (git-ignored). ``--quick`` writes everything to ``out`` (default ``results/quick/``): a
    quick reproduction is not the committed one.
    """
    out = out or ("results/quick" if quick else "results")
    board = out if quick else f"{out}/quick"
    steps = [
        ("demo", ["--out", out]),
        ("reproduce", ["--out", out] + (["--quick"] if quick else [])),
        ("leaderboard", ["--quick", "--out", board]),
    ]
    for name, argv in steps:
        t0 = time.perf_counter()
        print(f"\n=== arm-rod {name} {' '.join(argv)}", flush=True)
        rc = _run(name, argv)
        print(f"=== {name}: done in {time.perf_counter() - t0:.1f} s (exit {rc})", flush=True)
        if rc:
            return rc
    print(f"\nResults: {out}/demo.png, {out}/reproduction.md, {board}/leaderboard.md")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="arm-rod", description="ArmHoldingRod-v0: environment, iLQR expert, training.",
        epilog="Run 'arm-rod <command> --help' for the options of each command.")
    sub = parser.add_subparsers(dest="command", metavar="command")
    main_p = sub.add_parser("main", help="demo + thesis reproduction + quick leaderboard")
    main_p.add_argument("--quick", action="store_true",
                        help="coarse dt for the reproduction too (seconds instead of minutes)")
    main_p.add_argument("--out", default=None,
                        help="output folder (default: results, the leaderboard in "
                             "results/quick; with --quick everything in results/quick, "
                             "git-ignored)")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, help=help_text, add_help=False)
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    if argv[0] in COMMANDS:
        return _run(argv[0], argv[1:])
    args = parser.parse_args(argv)
    return run_main_job(args.quick, args.out)


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
