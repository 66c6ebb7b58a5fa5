"""The leaderboard's records file: every evaluated episode with its gripper path, to redraw the
reports without a model (``arm-rod leaderboard --redraw``).

``WORK/records.npz`` holds no pickle: a JSON text ``meta`` (records without their paths,
references, rows, suite, run information) and two numeric arrays, ``paths`` (all gripper paths
stacked, ``(P, 2)``) and ``offsets`` (record ``i`` is ``paths[offsets[i]:offsets[i + 1]]``);
reading it (``allow_pickle=False``) never runs code.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import atomic_write
from arm_env.train.common import json_default
from arm_env.train.policies import PolicyEntry

RECORDS_FILE = "records.npz"
RECORDS_FORMAT = "arm-rod-leaderboard-records-v1"


def save_records(path: Path, records: list[dict[str, Any]], refs: dict[str, Any],
                  entries: Sequence[PolicyEntry], suite: dict[str, Any],
                  run: dict[str, Any]) -> Path:
    """Save everything :func:`arm_env.train.reports.write_reports` needs (paths included) to
    ``path`` in the format of the module docstring, atomically."""
    rows = [{"name": e.name, "observation": e.observation, "control_dt": e.control_dt,
             "description": e.description} for e in entries]
    tracks = [np.asarray(r["path"], dtype=np.float64).reshape(-1, 2) for r in records]
    offsets = np.cumsum([0] + [len(t) for t in tracks]).astype(np.int64)
    meta = {"format": RECORDS_FORMAT,
            "records": [{k: v for k, v in r.items() if k != "path"} for r in records],
            "refs": refs, "entries": rows, "suite": suite, "run": run}
    text = np.array(json.dumps(meta, default=json_default))
    stacked = np.concatenate(tracks) if tracks else np.zeros((0, 2))

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, meta=text, paths=stacked, offsets=offsets)

    return atomic_write(path, writer)


def load_records(path: str | Path) -> dict[str, Any]:
    """Read a records file of :func:`save_records` (``allow_pickle=False``: never runs code).

    Raises:
        FileNotFoundError: no such file (the message says when a ``records.pkl`` of an older
            version lies beside it; it is never loaded, since a pickle can run code).
        ValueError: not a records file of this format.
    """
    path = Path(path)
    if not path.is_file():
        legacy = path.with_name("records.pkl")
        hint = (f"; {legacy} is a pickle written by an older version and is not loaded (loading "
                f"a pickle can run code): rerun the leaderboard to write {path.name}"
                if legacy.exists() else "; a leaderboard run writes it to its --work folder")
        raise FileNotFoundError(f"leaderboard records {path} not found{hint}")

    def bad(why: str) -> ValueError:
        return ValueError(f"not a leaderboard records file: {path} ({why})")

    try:
        with np.load(path, allow_pickle=False) as z:
            if not {"meta", "paths", "offsets"} <= set(z.files):
                raise bad("missing arrays meta, paths or offsets")
            text, stacked, offsets = z["meta"], z["paths"], z["offsets"]
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, ValueError) and str(exc).startswith("not a leaderboard"):
            raise
        raise bad(str(exc).splitlines()[0] if str(exc) else type(exc).__name__) from None
    if text.shape != () or text.dtype.kind != "U":
        raise bad("meta is not one text")
    try:
        meta = json.loads(str(text[()]))
    except ValueError:
        raise bad("meta is not JSON") from None
    if not isinstance(meta, dict) or meta.get("format") != RECORDS_FORMAT:
        raise bad(f"format {meta.get('format') if isinstance(meta, dict) else None!r}, this "
                  f"version reads {RECORDS_FORMAT!r}")
    records = meta.get("records")
    if not isinstance(records, list) or not all(isinstance(r, dict) for r in records):
        raise bad("records is not a list of objects")
    if stacked.ndim != 2 or stacked.shape[1] != 2 or stacked.dtype.kind != "f" \
            or offsets.shape != (len(records) + 1,) or offsets.dtype.kind != "i" \
            or offsets[0] != 0 or offsets[-1] != len(stacked) or np.any(np.diff(offsets) < 0):
        raise bad("paths and offsets do not fit the records")
    need = {"track", "policy", "task", "episode", "return", "normalized_score",
            "cost_gap_pct", "success", "wall_s"}
    for i, r in enumerate(records):
        if not need <= set(r):
            raise bad(f"record {i} lacks {sorted(need - set(r))}")
        r["path"] = stacked[offsets[i]:offsets[i + 1]]
    for key, kind in (("refs", dict), ("entries", list), ("suite", dict), ("run", dict)):
        if not isinstance(meta.get(key), kind):
            raise bad(f"{key} is not a JSON {kind.__name__}")
    if not all(isinstance(e, dict) and {"name", "observation", "control_dt", "description"}
               <= set(e) for e in meta["entries"]):
        raise bad("entries lack name, observation, control_dt or description")
    if not {"version", "env", "episodes"} <= set(meta["suite"]):
        raise bad("suite lacks version, env or episodes")
    return meta

