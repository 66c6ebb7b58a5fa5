"""Measured fact: several local minima; which one iLQR reaches depends on its start.

``reach_point`` and ``reach_speed`` (defaults, ``dt = 1e-3``) solved by the default solver (DDP,
``stop="expected"``) from the tuned warm start of each IK branch: the J reached and the
first-order measure ``|dJ/du| / |dJ/du(0)|`` (``baselines/adjoint.py``) there.

Run from the repository root: ``python scripts/evidence/local_minima.py``.
"""

from __future__ import annotations

from arm_env import ArmParams, make_task
from arm_env.baselines.adjoint import relative_gradient_norm
from arm_env.baselines.ilqr import solve
from arm_env.baselines.warm_start import warm_starts

params = ArmParams()
for name in ("reach_point", "reach_speed"):
    task = make_task(name, params)
    for branch, u in warm_starts(task, params, "tuned").items():
        sol = solve(task, params, u)
        rel = relative_gradient_norm(task, params, sol.controls)[2]
        print(f"{name} from tuned:{branch}: J = {sol.cost:.5f} ({sol.stop_reason}), "
              f"|g|/|g0| = {rel:.1e}, gripper error {100 * sol.final_distance:.2f} cm")
