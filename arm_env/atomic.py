"""Atomic file writes: every file the project writes goes through :func:`atomic_path`.

The content is written to a temporary file in the destination folder and moved onto the
destination with ``os.replace`` only when complete, so an interrupted run never leaves a
half-written table, figure, model or dataset file behind. Whole output folders (a training
run, a leaderboard, a dataset) go through :func:`atomic_dir` / :func:`replace_dir`, which swap a
complete new folder in and can always recover the old one (:func:`recover_dir`).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; ``os.replace`` it onto ``path`` on success.

    On an exception (``KeyboardInterrupt`` included) the temporary file is removed and
    ``path`` is left as it was. The file gets mode ``0o644`` (``mkstemp`` makes ``0o600``).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix,
                               dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write(path: str | os.PathLike[str], writer: Callable[[Path], Any]) -> Path:
    """Call ``writer(tmp_path)`` and move the result onto ``path`` atomically."""
    with atomic_path(path) as tmp:
        writer(tmp)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` to ``path`` atomically."""
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


# ---------------------------------------------------------------------- whole folders
_OLD_MARK = ".old-"
_NEW_MARK = ".new-"


def _old_copy(path: Path) -> Path:
    return path.with_name(f".{path.name}{_OLD_MARK}keep")


def recover_dir(path: str | os.PathLike[str]) -> Path | None:
    """Finish or undo a :func:`replace_dir` that a kill interrupted; return what was restored.

    :func:`replace_dir` moves the old folder to ``.NAME.old-keep`` before it moves the new
    one in. A kill between those two renames leaves ``path`` missing and the old copy beside
    it: it is moved back. Where both exist, the swap had completed and the old copy goes.
    """
    path = Path(path)
    old = _old_copy(path)
    if not old.exists():
        return None
    if path.exists():
        shutil.rmtree(old, ignore_errors=True)
        return None
    os.replace(old, path)
    return path


def recover_dirs(parent: str | os.PathLike[str]) -> list[Path]:
    """:func:`recover_dir` for every interrupted swap of a folder directly in ``parent``.

    Returns the folders moved back; a missing ``parent`` has none.
    """
    parent = Path(parent)
    suffix = f"{_OLD_MARK}keep"
    restored: list[Path] = []
    for old in sorted(parent.glob(f".*{suffix}")):
        path = parent / old.name[1:-len(suffix)]
        if old.name[1:-len(suffix)] and _old_copy(path) == old and recover_dir(path):
            restored.append(path)
    return restored


def replace_dir(new: str | os.PathLike[str], path: str | os.PathLike[str]) -> Path:
    """Move the complete folder ``new`` onto ``path``, never losing the old ``path``.

    The old folder (if any) is first renamed to ``.NAME.old-keep``, then ``new`` is renamed
    onto ``path``, then the old copy is removed. Each step is one ``os.replace``; a kill at
    any point leaves either the old or the new folder in place, or the old copy that
    :func:`recover_dir` (called first here, and by readers) moves back. An exception in the
    second rename (``ENOTEMPTY``, ``EXDEV``, an interrupt) moves the old folder back at once.
    """
    new, path = Path(new), Path(path)
    recover_dir(path)
    old = _old_copy(path)
    if path.exists():
        if not path.is_dir():
            raise NotADirectoryError(f"{path} exists and is not a folder")
        os.replace(path, old)
    try:
        os.replace(new, path)
    except BaseException:
        recover_dir(path)
        raise
    shutil.rmtree(old, ignore_errors=True)
    return path


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a fresh temporary folder next to ``path``; swap it in whole on success.

    A run writes every file of its output folder into the yielded folder; only when the block
    ends without an exception does :func:`replace_dir` put it in place of ``path``. A failed
    or killed run therefore never leaves a folder half old, half new. On an exception the
    temporary folder is removed.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"output folder {path} exists and is not a folder")
    path.parent.mkdir(parents=True, exist_ok=True)
    recover_dir(path)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}{_NEW_MARK}", dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, 0o755)
        replace_dir(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
