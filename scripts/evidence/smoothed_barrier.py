"""Obstacle barrier: a smoothed ``|s|^-2`` is a thin ridge that iLQR tunnels through.

The obstacle task at ``dt = 1e-2`` solved by iLQR (DDP, default config) from zero control and
from each warm start, with the package's barrier (``arm_env/costs.py``, ``ObstacleBarrier``)
and with ``1 / (s^2 + eps)``, whose height on the circle equals the package's
(``6 / delta^2``). The smallest clearance of the gripper from the circle is printed (negative:
inside the obstacle; the radius is 30 cm).

A cost term needs a cost-vector form to enter a :class:`arm_env.tasks.Task` (the solver's
compiled passes read only cost vectors), and ``1 / (s^2 + eps)`` has none. Both problems are
therefore solved by the solver's iteration on the independent numpy passes of
``tests/reference_ilqr.py`` (``reference_solve``, tested to agree with the solver), which
evaluate the cost through the task's methods: the smoothed problem is the barrier-free
``reach_point`` task (same target, weights and twist term) plus ``w1 / (s^2 + eps)`` in the
running cost (:class:`WithTerm`).

Run from the repository root: ``python scripts/evidence/smoothed_barrier.py`` (about a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from arm_env import ArmParams, costs, make_task
from arm_env.baselines.ilqr import ILQRConfig
from arm_env.baselines.warm_start import warm_starts

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from reference_ilqr import reference_solve  # noqa: E402


class SmoothedBarrier(costs.CostTerm):
    """``1 / (s^2 + eps)``, ``s = |e^3 - c|^2 - r^2``, with exact derivatives."""

    def __init__(self, center, radius, eps):
        self.center, self.radius, self.eps = np.asarray(center), radius, eps

    def derivatives(self, params, x, order=2, gauss_newton=False):
        x = np.asarray(x, dtype=np.float64)
        lengths = np.asarray(params.lengths)
        th = x[..., :3]
        e = np.stack([(lengths * np.cos(th)).sum(-1), (lengths * np.sin(th)).sum(-1)], -1)
        d = e - self.center
        s = (d * d).sum(-1) - self.radius**2
        den = s * s + self.eps
        de = np.stack([-lengths * np.sin(th), lengths * np.cos(th)], -1)  # (..., 3, 2)
        d2e = np.stack([-lengths * np.cos(th), -lengths * np.sin(th)], -1)
        ds = 2.0 * np.einsum("...ia,...a->...i", de, d)
        p1 = -2.0 * s / den**2
        p2 = (6.0 * s * s - 2.0 * self.eps) / den**3
        g = np.zeros(x.shape)
        g[..., :3] = p1[..., None] * ds
        d2s = 2.0 * np.einsum("...ia,...ja->...ij", de, de)
        idx = np.arange(3)
        d2s[..., idx, idx] += 2.0 * np.einsum("...ia,...a->...i", d2e, d)
        H = np.zeros(x.shape + (9,))
        H[..., :3, :3] = (p2[..., None, None] * ds[..., :, None] * ds[..., None, :]
                          + p1[..., None, None] * d2s)
        return 1.0 / den, (g if order >= 1 else None), (H if order >= 2 else None)


class WithTerm:
    """A task plus ``weight * term`` in its running cost, for ``reference_solve`` (which
    evaluates costs through these methods); everything else is the task's."""

    def __init__(self, task, term, weight):
        self.task, self.term, self.weight = task, term, weight

    def __getattr__(self, name):
        return getattr(self.task, name)

    def running_derivatives(self, params, x, order=2, gauss_newton=False, scale=1.0):
        v, g, H = self.task.running_derivatives(params, x, order, gauss_newton, scale)
        bv, bg, bH = self.term.derivatives(params, x, order, gauss_newton)
        w = self.weight * scale
        return (v + w * bv, None if g is None else g + w * bg, None if H is None else H + w * bH)

    def running_cost(self, params, x):
        return self.running_derivatives(params, x, order=0)[0]

    def cost_terms(self, params, states, controls):
        states = np.asarray(states, dtype=np.float64)
        parts = self.task.cost_terms(params, states, controls)
        parts["running"] = self.running_cost(params, states[..., :-1, :]).sum(-1) * params.dt
        return parts

    def total_cost(self, params, states, controls):
        parts = self.cost_terms(params, states, controls)
        return parts["terminal"] + parts["running"] + parts["effort"]


params = ArmParams(dt=1e-2)
base = make_task("obstacle", params)
cx, cy, r = base.obstacle
eps = base.running.delta**2 / 6.0
free = make_task("reach_point", params)
assert free.target_point == base.target_point and free.w_twist == base.w_twist \
    and free.w2 == base.w2 and free.w_final == base.w_final
smoothed = WithTerm(free, SmoothedBarrier((cx, cy), r, eps), base.w1)
config = ILQRConfig(max_iter=300)
starts = {"zeros": None,
          **{f"tuned:{k}": u for k, u in warm_starts(base, params, "tuned").items()},
          **{f"thesis:{k}": u for k, u in warm_starts(base, params, "thesis").items()}}
for label, task in (("package barrier", base), ("1/(s^2 + eps)", smoothed)):
    for name, u in starts.items():
        sol = reference_solve(task, params, u, config)
        clearance = base.obstacle_clearance(params, sol.states).min()
        print(f"{label:16s} from {name:17s} J = {sol.cost:8.4f}, {sol.iterations:3d} it, "
              f"min clearance {100 * clearance:7.2f} cm")
