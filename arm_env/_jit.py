"""Optional numba acceleration.

Every kernel in this package is written once, in plain numpy that indexes arrays as
``x[..., i]``: called on a ``(..., 9)`` array it is the batched numpy model, and the same
Python function compiled by :func:`numba.njit` is the per-state kernel used in tight loops.
numba is optional (``pip install arm-holding-rod[fast]``); set ``ARM_ROD_NUMBA=0`` to force
the pure-numpy path, which gives the same numbers.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

try:  # pragma: no cover - exercised by whichever path is installed
    if os.environ.get("ARM_ROD_NUMBA", "1") == "0":
        raise ImportError("disabled by ARM_ROD_NUMBA=0")
    import numba
    import numba.extending

    HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    HAVE_NUMBA = False


KERNEL_SOURCES = ("dynamics.py", "costs.py", "_jit.py")
"""Files whose kernels compiled functions in other files call (see :func:`drop_stale_caches`)."""
_MARKER = "arm_env-kernels.sha1"


def drop_stale_caches(cache_dirs: Iterable[Path], sources: Iterable[Path]) -> list[Path]:
    """Delete numba's cached machine code in ``cache_dirs`` if ``sources`` changed since.

    numba keys a cached function by its own file only: when a kernel it calls changes in
    another file, the stale machine code keeps running. A marker file in each cache folder
    records a hash of ``sources``; where it differs, the folder's ``*.nbi``/``*.nbc`` files go
    (recompiled on first use); a missing folder is created with its marker. Unwritable folders
    are left alone. With ``NUMBA_CACHE_DIR`` set numba caches elsewhere, which this does not
    watch. Returns the deleted files.
    """
    digest = hashlib.sha1()
    for src in sources:
        try:
            digest.update(Path(src).read_bytes())
        except OSError:
            continue
    stamp = digest.hexdigest()
    removed: list[Path] = []
    for folder in cache_dirs:
        folder = Path(folder)
        marker = folder / _MARKER
        try:
            if not folder.parent.is_dir() or (marker.exists() and marker.read_text() == stamp):
                continue
            folder.mkdir(exist_ok=True)  # a fresh checkout: mark it before anything is cached
            for f in list(folder.glob("*.nbi")) + list(folder.glob("*.nbc")):
                f.unlink(missing_ok=True)
                removed.append(f)
            marker.write_text(stamp)
        except OSError:
            continue
    return removed


def _package_cache_dirs() -> list[Path]:
    here = Path(__file__).resolve().parent
    # baselines/ ships as arm_env.baselines: inside arm_env/ when installed, beside it in the
    # repository (editable install)
    dirs = [here] + [d for d in (here / "baselines", here.parent / "baselines")
                     if (d / "riccati.py").exists()]
    return [d / "__pycache__" for d in dirs]


if HAVE_NUMBA:  # before any compiled function is first called (numba loads caches lazily)
    drop_stale_caches(_package_cache_dirs(),
                      [Path(__file__).resolve().parent / n for n in KERNEL_SOURCES])


def drop_caches(folder: Path) -> list[Path]:
    """Delete the cached machine code (``*.nbi``/``*.nbc``) in ``folder`` and, where ``folder``
    is one of this package's cache folders, in all of them; return the deleted files.

    Other files (``*.pyc``, the marker of :func:`drop_stale_caches`) stay. Files another
    process deleted first, or that cannot be deleted, are skipped.
    """
    folder = Path(folder).resolve()
    package = [d.resolve() for d in _package_cache_dirs()]
    folders = [folder] + ([d for d in package if d != folder] if folder in package else [])
    removed: list[Path] = []
    for d in folders:
        for f in sorted(d.glob("*.nbi")) + sorted(d.glob("*.nbc")):
            try:
                f.unlink()
            except OSError:
                continue
            removed.append(f)
    return removed


if HAVE_NUMBA:
    import warnings

    from numba.core.caching import FunctionCache

    class RecoveringCache(FunctionCache):
        """numba's on-disk cache of one function, recovering from unreadable cache files.

        numba unpickles ``*.nbi``/``*.nbc`` files without a guard: one truncated, emptied or
        overwritten file raises (``UnpicklingError``, ``EOFError``, ...) at every later first
        call of the function, in every process, until deleted by hand. Here a load error
        drops the cache (:func:`drop_caches`), warns once, and returns nothing, so that numba
        compiles the function again and saves a fresh cache. A save that fails (full disk,
        unreadable old index) warns and leaves the function compiled but uncached.
        """

        def load_overload(self, sig: Any, target_context: Any) -> Any:
            try:
                return super().load_overload(sig, target_context)
            except Exception as exc:  # any unreadable cache: recompile
                removed = drop_caches(Path(self.cache_path))
                warnings.warn(
                    f"numba cache of {self._py_func.__module__}.{self._py_func.__qualname__} "
                    f"in {self.cache_path} is unreadable ({type(exc).__name__}: {exc}); "
                    f"dropped {len(removed)} cached kernel files there, recompiling",
                    RuntimeWarning, stacklevel=2)
                return None

        def save_overload(self, sig: Any, data: Any) -> None:
            try:
                super().save_overload(sig, data)
            except Exception as exc:  # a cache that cannot be written: no cache
                warnings.warn(
                    f"numba cache of {self._py_func.__module__}.{self._py_func.__qualname__} "
                    f"could not be saved in {self.cache_path} ({type(exc).__name__}: {exc}); "
                    f"it is compiled again in the next process", RuntimeWarning, stacklevel=2)


def njit(fn: Callable[..., Any] | None = None, **kwargs: Any) -> Any:
    """``numba.njit(cache=True, ...)`` when numba is available, else the function itself.

    A cached function loads through :class:`RecoveringCache`: a corrupted cache file is
    dropped and the function recompiled instead of failing.
    """

    def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
        if not HAVE_NUMBA:
            return f
        kwargs.setdefault("cache", True)
        # numpy's semantics (x / 0 -> inf, no ZeroDivisionError), as on the numpy path; it
        # also spares the zero test before every division (~10 % on the solver's passes)
        kwargs.setdefault("error_model", "numpy")
        dispatcher = numba.njit(**kwargs)(f)
        if kwargs["cache"] and hasattr(dispatcher, "enable_caching"):
            dispatcher._cache = RecoveringCache(dispatcher.py_func)
        return dispatcher

    return wrap(fn) if fn is not None else wrap


def jitable(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Keep ``fn`` a plain Python (numpy) function, and make it callable from jitted code."""
    if HAVE_NUMBA:
        return numba.extending.register_jitable(fn)
    return fn


prange = numba.prange if HAVE_NUMBA else range
"""``numba.prange`` inside jitted code (parallel loop), ``range`` without numba."""


def any_nonzero(w):  # no annotations: numba matches the overload by signature
    """Whether any entry of ``w`` is nonzero: a scalar test in compiled code, ``np.any`` on
    the batched numpy path (where ``w`` may hold one weight per stacked task)."""
    return bool(np.any(np.asarray(w) != 0.0))


if HAVE_NUMBA:

    @numba.extending.overload(any_nonzero)
    def _any_nonzero_overload(w):
        if isinstance(w, numba.types.Number):
            return lambda w: w != 0.0
        return lambda w: np.any(w != 0.0)
