"""Physical and numerical parameters of the arm (thesis Appendix A)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from arm_env.validation import ArgumentTypeError, check_real, real_array

INERTIA_CONVENTIONS = {"physical": 1.0, "thesis": 4.0}

# Accepted ranges (ArmParams docstring). Together with the ranges of the tasks and the
# environment they keep every cost and reward finite (see arm_env.tasks).
LENGTH_RANGE = (1e-3, 100.0)  # m
MASS_RANGE = (1e-3, 1e3)  # kg
G_RANGE = (0.0, 100.0)  # m/s^2
DT_RANGE = (1e-6, 1.0)  # s
HORIZON_MAX = 1e4  # s
MAX_STEPS = 1_000_000  # N = horizon / dt


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the three-segment arm (upper arm, forearm, held rod).

    Every field is checked for type, finiteness and range (``ValueError`` naming the field and
    the accepted range; a ``bool`` or ``str`` is not a number):

    Attributes:
        lengths: segment lengths ``l_i`` [m], three real numbers in ``[1e-3, 100]``.
        masses: segment masses ``m_i`` [kg], three real numbers in ``[1e-3, 1e3]``.
        g: gravitational acceleration [m/s^2], acting along ``-y``, in ``[0, 100]``.
        inertia: ``"physical"`` (rotational energy ``I_i dth_i^2 / 2``) or ``"thesis"``
            (the thesis's ``w_i = 2 dth_i``, four times the rotational inertia;
            docs/model.md#inertia-convention).
        dt: time step of the explicit Euler discretization (3.4) [s], in ``[1e-6, 1]``.
        horizon: duration ``t_final - t_start`` of a movement [s], in ``(0, 1e4]``, an
            integer multiple ``N`` of ``dt`` with ``1 <= N <= 1e6``.
    """

    lengths: tuple[float, float, float] = (0.7, 0.7, 1.6)
    masses: tuple[float, float, float] = (0.8, 0.8, 1.2)
    g: float = 9.8
    inertia: str = "physical"
    dt: float = 1e-3
    horizon: float = 1.0
    constants: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lengths = _three(self.lengths, "lengths", LENGTH_RANGE, "m")
        masses = _three(self.masses, "masses", MASS_RANGE, "kg")
        object.__setattr__(self, "lengths", lengths)
        object.__setattr__(self, "masses", masses)
        g = check_real(self.g, "g", *G_RANGE, desc=f"in [0, {G_RANGE[1]:g}] m/s^2")
        object.__setattr__(self, "g", g)
        if not isinstance(self.inertia, str) or self.inertia not in INERTIA_CONVENTIONS:
            raise ValueError(
                f"unknown inertia convention {self.inertia!r}; "
                f"choose one of {sorted(INERTIA_CONVENTIONS)}"
            )
        dt = check_real(self.dt, "dt", 0.0, lo_open=True,
                        desc=f"positive, in [{DT_RANGE[0]:g}, {DT_RANGE[1]:g}] s")
        horizon = check_real(self.horizon, "horizon", 0.0, HORIZON_MAX, lo_open=True,
                             desc=f"positive, at most {HORIZON_MAX:g} s")
        n = horizon / dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            raise ValueError(
                f"horizon / dt must be a positive integer, got {horizon} / {dt} = {n}"
            )
        if not DT_RANGE[0] <= dt <= DT_RANGE[1]:
            raise ValueError(f"dt must be finite and positive, in [{DT_RANGE[0]:g}, "
                             f"{DT_RANGE[1]:g}] s, got {self.dt!r}")
        if round(n) > MAX_STEPS:
            raise ValueError(f"horizon / dt = {round(n)} steps is too many: at most "
                             f"{MAX_STEPS} steps per movement (raise dt or shorten horizon)")
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "horizon", horizon)
        object.__setattr__(self, "constants", _constants(lengths, masses, g,
                                                         INERTIA_CONVENTIONS[self.inertia]))

    @property
    def n_steps(self) -> int:
        """Number of control steps ``N`` (the grid has ``N + 1`` states)."""
        return round(self.horizon / self.dt)

    @property
    def reach(self) -> float:
        """Largest distance of the gripper from the shoulder, ``l_1 + l_2 + l_3`` [m]."""
        return sum(self.lengths)

    def replace(self, **changes: object) -> ArmParams:
        """A copy with some fields changed (``dataclasses.replace``)."""
        import dataclasses

        return dataclasses.replace(self, **changes)


def _three(value: Any, name: str, bounds: tuple[float, float],
           unit: str) -> tuple[float, float, float]:
    """Three real numbers in ``bounds`` (lengths, masses), as floats."""
    lo, hi = bounds
    if isinstance(value, (str, bytes)):
        raise ArgumentTypeError(f"{name} must be 3 real numbers, got {value!r}")
    arr = real_array(value, name)
    if arr.ndim != 1 or arr.shape[0] != 3:
        raise ValueError(f"lengths and masses need 3 values each, got {name} of shape "
                         f"{arr.shape}")
    if not all(np.isfinite(v) and lo <= v <= hi for v in arr):
        raise ValueError(f"{name} must be finite and positive, each in [{lo:g}, {hi:g}] "
                         f"{unit}, got {tuple(float(v) for v in arr)}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _constants(lengths, masses, g, beta) -> np.ndarray:
    """Constants of ``M`` and ``L`` (docs/model.md#inertia-matrix-and-bias) packed for the kernels.

    With ``a_ki = 1 (i<k), 1/2 (i=k), 0 (i>k)`` and ``mu_ij = sum_k m_k a_ki a_kj``:
    ``A_ij = mu_ij l_i l_j``, ``D_i = A_ii + beta m_i l_i^2 / 12``, ``G_i = g l_i sum_k m_k a_ki``.
    Layout: ``[l0, l1, l2, D0, D1, D2, A01, A02, A12, G0, G1, G2]``.
    """
    l = np.asarray(lengths)
    m = np.asarray(masses)
    a = np.zeros((3, 3))  # a[k, i]
    for k in range(3):
        for i in range(3):
            a[k, i] = 1.0 if i < k else (0.5 if i == k else 0.0)
    mu = np.einsum("k,ki,kj->ij", m, a, a)
    A = mu * np.outer(l, l)
    D = np.diag(A) + beta * m * l**2 / 12.0
    G = g * l * (m @ a)
    return np.array([*l, *D, A[0, 1], A[0, 2], A[1, 2], *G], dtype=np.float64)
