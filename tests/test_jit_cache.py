"""numba's cache goes stale when a kernel in another file changes: the marker check clears it;
a corrupted cache file is dropped and its kernel recompiled."""

from __future__ import annotations

import importlib
import os
import pickle
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from arm_env import _jit
from arm_env._jit import KERNEL_SOURCES, _package_cache_dirs, drop_stale_caches


def _cache(folder: Path) -> list[Path]:
    folder.mkdir()
    files = [folder / "riccati._backward_arm-279.py311.nbi",
             folder / "riccati._backward_arm-279.py311.1.nbc", folder / "keep.pyc"]
    for f in files:
        f.write_bytes(b"x")
    return files


def test_caches_are_dropped_when_a_kernel_source_changes(tmp_path: Path) -> None:
    src = tmp_path / "dynamics.py"
    src.write_text("def kernel(): return 1\n")
    nbi, nbc, pyc = _cache(tmp_path / "__pycache__")
    # first sight (no marker): the cache cannot be trusted
    assert set(drop_stale_caches([nbi.parent], [src])) == {nbi, nbc}
    assert pyc.exists() and not nbi.exists()
    # unchanged sources: new cache files are kept
    nbi.write_bytes(b"y")
    assert drop_stale_caches([nbi.parent], [src]) == [] and nbi.exists()
    # an edited kernel: dropped again
    src.write_text("def kernel(): return 2\n")
    assert drop_stale_caches([nbi.parent], [src]) == [nbi]
    # a fresh checkout: the folder is created with its marker, so that caches written next
    # (by another process, say) are kept
    fresh = tmp_path / "pkg" / "__pycache__"
    fresh.parent.mkdir()
    assert drop_stale_caches([fresh], [src]) == [] and (fresh / "arm_env-kernels.sha1").exists()
    (fresh / "f.nbi").write_bytes(b"z")
    assert drop_stale_caches([fresh], [src]) == []
    # missing packages and sources are no error
    assert drop_stale_caches([tmp_path / "nowhere" / "__pycache__"],
                             [tmp_path / "missing.py"]) == []


def test_the_package_watches_its_kernel_files() -> None:
    here = Path(__file__).resolve().parent.parent / "arm_env"
    assert all((here / name).exists() for name in KERNEL_SOURCES)
    dirs = _package_cache_dirs()
    assert dirs[0] == here / "__pycache__"
    assert any(d.parent.name == "baselines" for d in dirs)


# ---------------------------------------------------------------------- corrupted cache files
needs_numba = pytest.mark.skipif(not _jit.HAVE_NUMBA, reason="numba not installed")

PROBE = """
import warnings
import numpy as np
from arm_env import dynamics
from arm_env.params import ArmParams
x = np.zeros(9)
x[0] = 0.3
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    a = dynamics._accel_nb(x, ArmParams().constants)
print(repr(tuple(float(v) for v in a)))
print(sum(dynamics._accel_nb.stats.cache_hits.values()))
for w in caught:
    print("WARNING", w.message)
"""


def _probe(cache_dir: Path) -> tuple[str, int, list[str], subprocess.CompletedProcess]:
    """Call one cached kernel in a fresh process whose numba cache is ``cache_dir``."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    res = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True,
                         text=True, timeout=120)
    lines = res.stdout.splitlines()
    assert res.returncode == 0 and len(lines) >= 2, res.stderr[-3000:]
    return lines[0], int(lines[1]), [ln for ln in lines[2:] if ln.startswith("WARNING")], res


@pytest.fixture(scope="module")
def warm_cache(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """A numba cache folder (``NUMBA_CACHE_DIR``, never the shared ``__pycache__``) holding
    the compiled kernel, and the kernel's result."""
    folder = tmp_path_factory.mktemp("numba-cache")
    result, hits, _, _ = _probe(folder)
    assert hits == 0
    return folder, result


def _corrupt(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "random":
        # seeded: the same garbage every run (os.urandom made one CI run in many differ)
        path.write_bytes(random.Random(20261215).randbytes(max(len(data), 64)))
    elif how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    else:
        path.write_bytes(b"")


@needs_numba
@pytest.mark.parametrize("how", ["random", "truncated", "empty"])
@pytest.mark.parametrize("kind", ["nbi", "nbc"])
def test_a_corrupted_cache_file_is_dropped_and_recompiled(warm_cache, tmp_path: Path,
                                                          kind: str, how: str) -> None:
    """Before: every later run failed (UnpicklingError / EOFError) until the file was
    deleted by hand. Now the run warns, recompiles, and saves a sound cache."""
    source, expected = warm_cache
    folder = tmp_path / "cache"
    shutil.copytree(source, folder)
    files = sorted(folder.rglob(f"dynamics._accel_kernel-*.{kind}"))
    assert len(files) == 1
    _corrupt(files[0], how)
    result, hits, warned, _ = _probe(folder)
    assert result == expected and hits == 0
    assert len(warned) == 1 and "unreadable" in warned[0] and "recompiling" in warned[0]
    index = next(folder.rglob("dynamics._accel_kernel-*.nbi"))
    with open(index, "rb") as f:  # rewritten whole: numba's version, then the overloads
        assert isinstance(pickle.load(f), str) and pickle.loads(f.read())
    if kind == "nbi" and how == "random":  # and the next run loads it, silently
        result, hits, warned, _ = _probe(folder)
        assert result == expected and hits == 1 and warned == []


@needs_numba
def test_every_cached_kernel_of_the_package_recovers() -> None:
    """Every compiled function with ``cache=True`` in arm_env and its baselines loads through
    the recovering cache (they all come from ``_jit.njit``)."""
    import pkgutil

    from numba.core.caching import NullCache
    from numba.core.dispatcher import Dispatcher

    import arm_env
    import arm_env.baselines

    cached, other = [], []
    for pkg in (arm_env, arm_env.baselines):
        for info in pkgutil.iter_modules(pkg.__path__, pkg.__name__ + "."):
            if info.name.endswith((".cli", ".demo", ".reproduce", ".__main__")):
                continue
            try:
                module = importlib.import_module(info.name)
            except ImportError:  # an optional extra
                continue
            for name, obj in vars(module).items():
                if isinstance(obj, Dispatcher) and not isinstance(obj._cache, NullCache):
                    (cached if isinstance(obj._cache, _jit.RecoveringCache) else other).append(
                        f"{info.name}.{name}")
    assert other == [] and len(cached) >= 10, (other, cached)


@needs_numba
def test_recovery_in_an_in_tree_cache(tmp_path: Path, monkeypatch) -> None:
    """A kernel of any module (here one in ``tmp_path``) cached next to its source: the
    corrupted index is dropped, the kernel recompiled; other folders are left alone."""
    (tmp_path / "kern_mod.py").write_text(
        "from arm_env._jit import njit\n\n\n@njit\ndef plus_one(x):\n    return x + 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("kern_mod")
    assert module.plus_one(1) == 2
    index = next((tmp_path / "__pycache__").glob("kern_mod.plus_one-*.nbi"))
    index.write_bytes(b"\x80\x04garbage")
    sys.modules.pop("kern_mod")
    module = importlib.import_module("kern_mod")  # a fresh dispatcher, as in a new process
    with pytest.warns(RuntimeWarning, match="unreadable.*dropped 2 cached kernel files"):
        assert module.plus_one(2) == 3
    assert index.exists() and sum(module.plus_one.stats.cache_misses.values()) == 1
    sys.modules.pop("kern_mod")


def test_drop_caches_in_a_package_folder_drops_all_of_the_package(tmp_path: Path,
                                                                   monkeypatch) -> None:
    pkg = [tmp_path / "a" / "__pycache__", tmp_path / "b" / "__pycache__"]
    keep = []
    for d in pkg + [tmp_path / "c" / "__pycache__"]:
        d.mkdir(parents=True)
        for name in ("k.f-1.py311.nbi", "k.f-1.py311.1.nbc", "k.cpython-311.pyc",
                     "arm_env-kernels.sha1"):
            (d / name).write_bytes(b"x")
        keep += [d / "k.cpython-311.pyc", d / "arm_env-kernels.sha1"]
    monkeypatch.setattr(_jit, "_package_cache_dirs", lambda: pkg)
    assert len(_jit.drop_caches(pkg[1])) == 4  # both package folders
    assert len(_jit.drop_caches(tmp_path / "c" / "__pycache__")) == 2  # that folder only
    assert all(f.exists() for f in keep)
    assert not list(tmp_path.rglob("*.nb[ic]"))
