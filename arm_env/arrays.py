"""Input checks for the compiled kernels' public wrappers.

numba does not check bounds: an array of the wrong shape handed to a compiled pass reads past
its end and returns garbage. The wrappers therefore pass every array through
:func:`as_float_array` first, which gives a clear ``ValueError`` instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arm_env.validation import ArgumentTypeError, real_array


def as_float_array(value: Any, shape: tuple[int, ...], name: str) -> np.ndarray:
    """``value`` as a C-contiguous float64 array of exactly ``shape``, else ``ValueError``.

    Also rejects values that are not arrays of real numbers (``None``, ragged lists, strings,
    bools, complex numbers: :func:`arm_env.validation.real_array`), without coercing them.
    """
    if (type(value) is np.ndarray and value.dtype == np.float64 and value.shape == shape
            and value.flags.c_contiguous):
        return value
    try:
        arr = np.ascontiguousarray(real_array(value, name))
    except ArgumentTypeError as exc:
        raise ValueError(f"{name} must be a float array of shape {shape}, got "
                         f"{type(value).__name__}") from exc
    if arr.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {arr.shape}")
    return arr
