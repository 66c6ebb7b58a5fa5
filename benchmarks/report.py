"""Benchmark reports: what a benchmark prints also lands in ``results/<name>.md``.

``with tee_report(path, title):`` copies everything the block prints to the terminal into a
Markdown file that starts with the command, the date, the git commit and the machine (CPU,
core count, Python, numpy and numba versions). The file is written atomically when the block
ends without an error, so a README can link the latest measured numbers instead of pasting
them.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import io
import os
import platform
import shlex
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def git_commit() -> str:
    """Short commit of the working tree (``+dirty`` when tracked files are modified)."""
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                             capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (sha or "unknown") + ("+dirty" if dirty.strip() else "")


def machine() -> str:
    """CPU model, cores and the library versions that set the speed."""
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    parts = [cpu, f"{os.cpu_count()} cores", f"Python {platform.python_version()}"]
    for module in ("numpy", "numba", "gymnasium"):
        mod = sys.modules.get(module)
        if mod is not None:
            parts.append(f"{module} {mod.__version__}")
    return ", ".join(parts)


class _Tee(io.TextIOBase):
    def __init__(self, *streams: io.TextIOBase) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()


@contextlib.contextmanager
def tee_report(path: str | os.PathLike[str] | None, title: str) -> Iterator[None]:
    """Print as usual and, if ``path`` is given, also write it all to ``path`` (Markdown)."""
    if path is None:
        yield
        return
    buffer = io.StringIO()
    started = _dt.datetime.now(_dt.timezone.utc)
    with contextlib.redirect_stdout(_Tee(sys.stdout, buffer)):
        yield
    from arm_env.atomic import write_text

    command = "python " + shlex.join([os.path.relpath(sys.argv[0], ROOT), *sys.argv[1:]])
    header = (f"# {title}\n\n"
              f"- command: `{command}`\n"
              f"- date: {started:%Y-%m-%d %H:%M} UTC\n"
              f"- commit: {git_commit()}\n"
              f"- machine: {machine()}\n\n")
    write_text(path, header + buffer.getvalue())
    print(f"wrote {path}")
