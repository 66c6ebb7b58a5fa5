"""Physical and numerical parameters of the arm (thesis Appendix A)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

INERTIA_CONVENTIONS = {"physical": 1.0, "thesis": 4.0}


@dataclass(frozen=True)
class ArmParams:
    """Parameters of the three-segment arm (upper arm, forearm, held rod).

    Attributes:
        lengths: segment lengths ``l_i`` [m].
        masses: segment masses ``m_i`` [kg].
        g: gravitational acceleration [m/s^2], acting along ``-y``.
        inertia: ``"physical"`` (rotational energy ``I_i dth_i^2 / 2``) or ``"thesis"``
            (the thesis's ``w_i = 2 dth_i``, four times the rotational inertia; SPEC §1).
        dt: time step of the explicit Euler discretization (3.4) [s].
        horizon: duration ``t_final - t_start`` of a movement [s].
    """

    lengths: tuple[float, float, float] = (0.7, 0.7, 1.6)
    masses: tuple[float, float, float] = (0.8, 0.8, 1.2)
    g: float = 9.8
    inertia: str = "physical"
    dt: float = 1e-3
    horizon: float = 1.0
    constants: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        lengths = tuple(float(v) for v in self.lengths)
        masses = tuple(float(v) for v in self.masses)
        object.__setattr__(self, "lengths", lengths)
        object.__setattr__(self, "masses", masses)
        if len(lengths) != 3 or len(masses) != 3:
            raise ValueError(
                f"lengths and masses need 3 values each, got {len(lengths)} and {len(masses)}"
            )
        for name, vals in (("lengths", lengths), ("masses", masses)):
            if not all(math.isfinite(v) and v > 0 for v in vals):
                raise ValueError(f"{name} must be finite and positive, got {vals}")
        if not (math.isfinite(self.g) and self.g >= 0):
            raise ValueError(f"g must be finite and >= 0, got {self.g}")
        if self.inertia not in INERTIA_CONVENTIONS:
            raise ValueError(
                f"unknown inertia convention {self.inertia!r}; "
                f"choose one of {sorted(INERTIA_CONVENTIONS)}"
            )
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be finite and positive, got {self.dt}")
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ValueError(f"horizon must be finite and positive, got {self.horizon}")
        n = self.horizon / self.dt
        if abs(n - round(n)) > 1e-6 * max(1.0, n) or round(n) < 1:
            raise ValueError(
                f"horizon / dt must be a positive integer, got {self.horizon} / {self.dt} = {n}"
            )
        object.__setattr__(self, "constants", _constants(lengths, masses, self.g,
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


def _constants(lengths, masses, g, beta) -> np.ndarray:
    """Constants of ``M`` and ``L`` (SPEC §1) packed for the kernels.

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
