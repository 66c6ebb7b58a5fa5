"""Weights: the terminal weight of reach_state, the barrier weight of the obstacle tasks.

The multi-start expert on the full problem (``dt = 1e-3``, physical inertia, default targets):

* ``reach_state`` (Fig. 3 target) for ``w_final`` = 1 (the thesis as written), 1e3 and 1e4
  (the default): the final gripper's distance from the target state's gripper point;
* the barrier-free ``reach_point`` and the obstacle task for ``w1`` = 1e-2 (``obstacle``), 1e-4
  (``obstacle_less``) and 1e-5: the smallest clearance of the gripper from the default
  obstacle's circle (negative: inside).

Also prints the peak torque rate and torque of each default task's optimum.

Run from the repository root: ``python scripts/evidence/weights.py``.
"""

from __future__ import annotations

import numpy as np

from arm_env import TASK_NAMES, ArmParams, make_task
from arm_env.baselines.expert import solve_expert

params = ArmParams()
for w_final in (1.0, 1e3, 1e4):
    sol = solve_expert(make_task("reach_state", params, w_final=w_final), params)
    print(f"reach_state, w_final = {w_final:g}: J* = {sol.cost:.6g}, final gripper "
          f"{100 * sol.final_distance:.2f} cm from the target")
obstacle = make_task("obstacle", params)
for name, w1 in (("reach_point", None), ("obstacle", 1e-2), ("obstacle", 1e-4),
                 ("obstacle", 1e-5)):
    task = make_task(name, params) if w1 is None else make_task(name, params, w1=w1)
    sol = solve_expert(task, params)
    clearance = obstacle.obstacle_clearance(params, sol.states).min()
    print(f"{name}, w1 = {w1}: J* = {sol.cost:.6g}, min clearance {100 * clearance:.2f} cm")
for name in TASK_NAMES:
    sol = solve_expert(make_task(name, params), params)
    print(f"{name} (defaults): max |u*| = {np.abs(sol.controls).max():.1f} N m/s, "
          f"max |tau| = {np.abs(sol.states[:, 6:9]).max():.1f} N m")
