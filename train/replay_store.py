"""An SB3 replay buffer saved as plain arrays (``.npz``, no pickle), so that an off-policy
grid job (SAC, TD3, TQC) can be continued to a larger budget (``arm-rod grid --extend``,
docs/rl_baselines.md).

SB3's own ``save_replay_buffer`` pickles the whole buffer object; these files hold only the
buffer's arrays and its write position, read back with ``np.load(allow_pickle=False)`` and
checked against the buffer they are loaded into (shapes, dtypes, finiteness, position), so a
file from elsewhere can neither run code nor fill the buffer with something of another shape.

Only :class:`stable_baselines3.common.buffers.ReplayBuffer` itself is supported (the grid's
learners use it; a dictionary or memory-optimized buffer is refused with a message).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

REPLAY_FILE = "replay_buffer.npz"
"""The file name in a grid job's folder (git-ignored: tens of MB)."""
REPLAY_FORMAT = "arm-rod-replay-1"
ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def _check_supported(buffer: Any) -> None:
    from stable_baselines3.common.buffers import ReplayBuffer

    if type(buffer) is not ReplayBuffer:
        raise TypeError(f"only SB3's ReplayBuffer can be saved as arrays, got "
                        f"{type(buffer).__name__}")
    if buffer.optimize_memory_usage:
        raise ValueError("a memory-optimized ReplayBuffer (optimize_memory_usage=True) "
                         "is not supported")


def save_replay_buffer(buffer: Any, path: str | Path) -> Path:
    """Write ``buffer``'s filled rows and write position to ``path`` (not atomic by itself:
    the grid writes it inside :func:`arm_env.atomic.atomic_dir`)."""
    _check_supported(buffer)
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: getattr(buffer, name)[:rows] for name in ARRAYS}
    with open(path, "wb") as fh:  # a handle: np.savez would append ".npz" to a bare name
        np.savez(fh, format=np.array(REPLAY_FORMAT), pos=np.array(buffer.pos, dtype=np.int64),
                 full=np.array(buffer.full), buffer_size=np.array(buffer.buffer_size,
                                                                  dtype=np.int64),
                 **arrays)
    return Path(path)


def load_replay_buffer(buffer: Any, path: str | Path) -> int:
    """Fill ``buffer`` (a fresh buffer of the same model) from ``path``; returns the number
    of transitions loaded. Raises ``ValueError`` naming the problem when the file is not one
    of these, or does not fit ``buffer``."""
    _check_supported(buffer)
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            files = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable replay-buffer file ({exc})") from None
    missing = [k for k in ("format", "pos", "full", "buffer_size", *ARRAYS) if k not in files]
    if missing:
        raise ValueError(f"{path}: not a replay-buffer file of this project (missing "
                         f"{', '.join(missing)})")
    if str(files["format"]) != REPLAY_FORMAT:
        raise ValueError(f"{path}: format {str(files['format'])!r}, expected {REPLAY_FORMAT!r}")
    size = int(files["buffer_size"])
    if size != buffer.buffer_size:
        raise ValueError(f"{path}: saved from a buffer of {size} rows, this one has "
                         f"{buffer.buffer_size}")
    full, pos = bool(files["full"]), int(files["pos"])
    rows = files["observations"].shape[0] if files["observations"].ndim else -1
    if not 0 <= pos < size or rows != (size if full else pos):
        raise ValueError(f"{path}: inconsistent position (pos {pos}, full {full}, {rows} rows "
                         f"of {size})")
    for name in ARRAYS:
        target, saved = getattr(buffer, name), files[name]
        if saved.shape != (rows, *target.shape[1:]):
            raise ValueError(f"{path}: {name} has shape {saved.shape}, the buffer needs "
                             f"{(rows, *target.shape[1:])}")
        if saved.dtype != target.dtype:
            raise ValueError(f"{path}: {name} is {saved.dtype}, the buffer holds {target.dtype}")
        if saved.dtype.kind == "f" and not np.all(np.isfinite(saved)):
            raise ValueError(f"{path}: {name} holds non-finite values")
    for name in ARRAYS:
        getattr(buffer, name)[:rows] = files[name]
    buffer.pos, buffer.full = pos, full
    return rows * buffer.n_envs
