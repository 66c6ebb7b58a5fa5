"""Shared argument checks: every public constructor and option of the package goes through these.

Rules, one place for all of them:

* numbers are real numbers: ``int``, ``float``, numpy integer and floating scalars (and 0-d
  numeric arrays). ``bool`` is not a number (``action_bound=True`` is refused), a string is
  not a number (``max_iter="5"`` is refused), and an integer field takes no float
  (``threads=2.7`` is refused, and so is ``2.0``); nothing is coerced;
* every real number must be finite and inside a documented range (the range of each field is
  in its class's docstring), so that no accepted combination can overflow to ``inf`` or make a
  ``NaN`` downstream;
* flags are ``bool`` (or ``numpy.bool_``); choices are strings from a fixed list.

A value of the wrong type raises :class:`ArgumentTypeError` (a ``TypeError`` that is also a
``ValueError``, so either ``except`` clause catches it); a value of the right type outside its
range raises ``ValueError``. Every message names the parameter, the value and what is accepted.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

__all__ = [
    "ArgumentTypeError",
    "check_bool",
    "check_choice",
    "check_real",
    "check_vector",
    "real_array",
    "range_text",
]


class ArgumentTypeError(TypeError, ValueError):
    """An argument of the wrong type (e.g. a ``bool`` or a ``str`` where a number is needed).

    Both a ``TypeError`` and a ``ValueError``: callers that catch either see it.
    """


def _num(v: float) -> str:
    return f"{v:g}"


def range_text(lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False,
               hi_open: bool = False) -> str:
    """``"> 0 and <= 1e+12"``-style text of an interval (``""`` for the whole real line)."""
    parts = []
    if lo > -math.inf:
        parts.append(f"{'>' if lo_open else '>='} {_num(lo)}")
    if hi < math.inf:
        parts.append(f"{'<' if hi_open else '<='} {_num(hi)}")
    return " and ".join(parts)


def _describe(value: Any) -> str:
    text = repr(value)
    if len(text) > 80:
        text = text[:77] + "..."
    return f"{text} ({type(value).__name__})"


def _is_bool(value: Any) -> bool:
    return isinstance(value, (bool, np.bool_)) or (
        isinstance(value, np.ndarray) and value.dtype.kind == "b")


def check_real(value: Any, name: str, lo: float = -math.inf, hi: float = math.inf, *,
               lo_open: bool = False, hi_open: bool = False, integer: bool = False,
               desc: str | None = None) -> Any:
    """``value`` as a Python ``float`` (``int`` with ``integer``) after checking it.

    Args:
        value: the argument.
        name: its name, for the message.
        lo, hi: the accepted interval (closed unless ``lo_open`` / ``hi_open``).
        integer: accept only integers (``int`` or a numpy integer; not ``bool``, not a float
            even if integral).
        desc: text of the accepted range in the message (default: from ``lo``, ``hi``).

    Raises:
        ArgumentTypeError: not a real number (``bool``, ``str``, ``None``, an array, ...), or
            not an integer where one is needed.
        ValueError: not finite, or outside the interval.
    """
    cond = desc if desc is not None else range_text(lo, hi, lo_open=lo_open, hi_open=hi_open)
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value[()]
    if _is_bool(value) or isinstance(value, (str, bytes)):
        kind = "an integer" if integer else "a real number"
        raise ArgumentTypeError(f"{name} must be {kind}{' ' + cond if cond else ''}, got "
                                f"{_describe(value)}: bools and strings are not numbers")
    if integer:
        if not isinstance(value, (numbers.Integral, np.integer)):
            raise ArgumentTypeError(f"{name} must be an integer{' ' + cond if cond else ''}, "
                                    f"got {_describe(value)}")
        out: Any = int(value)
        ok = ((lo < out if lo_open else lo <= out) and (out < hi if hi_open else out <= hi))
        if not ok:
            raise ValueError(f"{name} must be an integer {cond}, got {value!r}")
        return out
    if not isinstance(value, (numbers.Real, np.integer, np.floating)):
        raise ArgumentTypeError(f"{name} must be a real number{' ' + cond if cond else ''}, "
                                f"got {_describe(value)}")
    out = float(value)
    ok = math.isfinite(out) and (lo < out if lo_open else lo <= out) and (
        out < hi if hi_open else out <= hi)
    if not ok:
        raise ValueError(f"{name} must be finite{' and ' + cond if cond else ''}, "
                         f"got {value!r}")
    return out


def check_bool(value: Any, name: str) -> bool:
    """``value`` if it is ``True`` or ``False`` (``numpy.bool_`` too), else
    :class:`ArgumentTypeError` (``"no"``, ``1`` and ``None`` are refused)."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise ArgumentTypeError(f"{name} must be True or False, got {_describe(value)}")


def check_choice(value: Any, what: str, choices: Iterable[str]) -> str:
    """``value`` if it is one of the strings ``choices``, else ``ValueError``
    ("unknown ``what`` 'x'; choose one of [...]")."""
    options = list(choices)
    if not (isinstance(value, str) and value in options):
        raise ValueError(f"unknown {what} {value!r}; choose one of {options}")
    return value


def _contains_bool(value: Any, depth: int = 0) -> bool:
    """Whether a (nested) list or tuple holds a ``bool`` (numpy would turn it into 1.0)."""
    if depth > 32:
        return False
    return any(_is_bool(v) or (isinstance(v, (list, tuple)) and _contains_bool(v, depth + 1))
               for v in value)


def real_array(value: Any, name: str) -> np.ndarray:
    """``value`` as a float64 array, refusing what is not an array of real numbers.

    ``None``, strings, bools, complex numbers and ragged or mixed sequences raise
    :class:`ArgumentTypeError` naming ``name``; int and float arrays (any precision) and
    sequences of real numbers are accepted. Finiteness and shape are not checked here.
    """
    if value is None or isinstance(value, (str, bytes)):
        raise ArgumentTypeError(f"{name} must be an array of real numbers, got "
                                f"{_describe(value)}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged sequences
        raise ArgumentTypeError(f"{name} must be an array of real numbers, got "
                                f"{_describe(value)}") from exc
    kind = arr.dtype.kind
    if kind in "iuf" and isinstance(value, (list, tuple)) and _contains_bool(value):
        raise ArgumentTypeError(f"{name} must be an array of real numbers; bools are not "
                                f"numbers, got {_describe(value)}")
    if kind == "O":
        flat = arr.ravel()
        if not all(isinstance(v, (numbers.Real, np.integer, np.floating)) and not _is_bool(v)
                   for v in flat):
            raise ArgumentTypeError(f"{name} must be an array of real numbers, got "
                                    f"{_describe(value)}")
        return arr.astype(np.float64)
    if kind not in "iuf":
        raise ArgumentTypeError(f"{name} must be an array of real numbers, got an array of "
                                f"dtype {arr.dtype} ({_describe(value)})")
    return np.asarray(arr, dtype=np.float64)


def check_vector(value: Any, name: str, size: int, bound: float | Sequence[float] = math.inf,
                 unit: str = "") -> tuple[float, ...]:
    """``value`` as a tuple of ``size`` finite floats with ``|value_i| <= bound_i``.

    ``bound`` is one number or one per entry. Raises :class:`ArgumentTypeError` for a
    non-numeric value and ``ValueError`` for a wrong size, a non-finite entry or one out of
    bounds.
    """
    arr = real_array(value, name)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have {size} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    limit = np.broadcast_to(np.asarray(bound, dtype=np.float64), (size,))
    bad = np.flatnonzero(~(np.abs(arr) <= limit))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{name}[{i}] = {arr[i]:g} is out of range: each entry must satisfy "
                         f"|{name}[i]| <= {_num(limit[i])}{' ' + unit if unit else ''}, "
                         f"got {arr.tolist()}")
    return tuple(float(v) for v in arr)
