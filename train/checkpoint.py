"""An SB3 replay buffer as plain arrays: save and restore it without pickle.

SB3's own ``save_replay_buffer`` pickles the whole buffer object, and loading a pickle runs
code. A run that must survive the end of its session (``benchmarks/rl_defaults.py``
checkpoints) keeps the buffer's filled rows in an ``.npz`` instead, read back with
``allow_pickle=False`` into the fresh buffer of a model built with the same settings, after
checking that every array has the shape and dtype that buffer expects.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

FIELDS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
FORMAT = "arm-rod-replay-buffer-v1"


def _filled(buffer: Any) -> int:
    return int(buffer.buffer_size if buffer.full else buffer.pos)


def save_replay_buffer(buffer: Any, path: str | Path) -> Path:
    """Write the filled rows of an SB3 ``ReplayBuffer`` (and its ``pos``/``full``) to
    ``path`` (``.npz``, plain arrays). The caller makes the write atomic."""
    n = _filled(buffer)
    arrays = {name: getattr(buffer, name)[:n] for name in FIELDS if hasattr(buffer, name)}
    np.savez(path, format=np.array(FORMAT), pos=np.array(buffer.pos),
             full=np.array(bool(buffer.full)), buffer_size=np.array(buffer.buffer_size),
             **arrays)
    return Path(path)


def load_replay_buffer(buffer: Any, path: str | Path) -> int:
    """Fill an SB3 ``ReplayBuffer`` from :func:`save_replay_buffer`'s file; returns the
    number of rows restored.

    Raises:
        ValueError: the file is not such a buffer, or its arrays do not fit ``buffer``
            (another size, observation or action space).
    """
    with np.load(path, allow_pickle=False) as f:
        if "format" not in f.files or str(f["format"]) != FORMAT:
            raise ValueError(f"{path} is not a saved replay buffer ({FORMAT})")
        if int(f["buffer_size"]) != buffer.buffer_size:
            raise ValueError(f"{path}: buffer size {int(f['buffer_size'])}, the model's is "
                             f"{buffer.buffer_size}")
        pos, full = int(f["pos"]), bool(f["full"])
        n = buffer.buffer_size if full else pos
        if not 0 <= pos <= buffer.buffer_size:
            raise ValueError(f"{path}: position {pos} outside the buffer")
        for name in FIELDS:
            if not hasattr(buffer, name):
                continue
            target = getattr(buffer, name)
            if name not in f.files:
                raise ValueError(f"{path} lacks {name!r}")
            data = f[name]
            if data.shape != (n, *target.shape[1:]) or data.dtype != target.dtype:
                raise ValueError(f"{path}: {name} is {data.dtype}{list(data.shape)}, the "
                                 f"model's buffer needs {target.dtype}{[n, *target.shape[1:]]}")
            target[:n] = data
    buffer.pos, buffer.full = pos, full
    return n
