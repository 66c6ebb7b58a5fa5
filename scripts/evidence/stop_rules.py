"""Measured fact: the stop rule (4.1) ``|dJ| < 1e-2`` fires on plateaus, more so at coarse dt.

The default solver (DDP) from zero control with ``stop="thesis"`` and with ``stop="expected"``
on three tasks at ``dt = 1e-3`` and ``1e-2``; the relative gap of J shows how far (4.1) stopped
from the stationary point the ``expected`` rule reaches.

Run from the repository root: ``python scripts/evidence/stop_rules.py``.
"""

from __future__ import annotations

from arm_env import ArmParams, make_task
from arm_env.baselines.ilqr import ILQRConfig, solve

for dt in (1e-3, 1e-2):
    params = ArmParams(dt=dt)
    for name in ("reach_point", "reach_speed", "obstacle"):
        task = make_task(name, params)
        a = solve(task, params, config=ILQRConfig(stop="thesis"))
        b = solve(task, params, config=ILQRConfig(stop="expected"))
        print(f"dt = {dt:g}, {name:12s} (4.1): {a.iterations:3d} it, J = {a.cost:.5f}; "
              f"expected: {b.iterations:3d} it, J = {b.cost:.5f}; "
              f"gap {(a.cost - b.cost) / b.cost:+.1e}")
