"""Optional numba acceleration.

Every kernel in this package is written once, in plain numpy that indexes arrays as
``x[..., i]``: called on a ``(..., 9)`` array it is the batched numpy model, and the same
Python function compiled by :func:`numba.njit` is the per-state kernel used in tight loops.
numba is optional (``pip install arm-holding-rod[fast]``); set ``ARM_ROD_NUMBA=0`` to force
the pure-numpy path, which gives the same numbers.
"""

from __future__ import annotations

import os
from collections.abc import Callable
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


def njit(fn: Callable[..., Any] | None = None, **kwargs: Any) -> Any:
    """``numba.njit(cache=True, ...)`` when numba is available, else the function itself."""

    def wrap(f: Callable[..., Any]) -> Callable[..., Any]:
        if not HAVE_NUMBA:
            return f
        kwargs.setdefault("cache", True)
        # numpy's semantics (x / 0 -> inf, no ZeroDivisionError), as on the numpy path; it
        # also spares the zero test before every division (~10 % on the solver's passes)
        kwargs.setdefault("error_model", "numpy")
        return numba.njit(**kwargs)(f)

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
