"""Erratum (4.3)-(4.6): expanding about ``xbar + dx`` counts the control gradient twice.

At a stationary point of (3.5) the gradient ``dJ/du^k = r_u^k + f_u^k' lambda^{k+1}`` vanishes
(``r_u = 2 w2 dt ubar``, ``lambda`` the costate of ``baselines/adjoint.py``). The consistent
correction ``-(r_uu)^-1 (r_u + f_u' lambda)`` is then zero; the printed (4.5) subtracts ``ubar``
once more and proposes ``du = -ubar``: the optimum is not a fixed point of the literal iteration.
Also prints the peak torque rate and torque of that optimum.

Run from the repository root: ``python scripts/evidence/literal_expansion.py``.
"""

from __future__ import annotations

import numpy as np

from arm_env import ArmParams, make_task
from arm_env.baselines.adjoint import costate
from arm_env.baselines.expert import solve_expert

params = ArmParams(inertia="thesis")
task = make_task("reach_state", params, preset="thesis")  # the Fig. 3 problem as stated
sol = solve_expert(task, params)
lam = costate(task, params, sol.states)  # row k: lambda^{k+1}
r_uu = 2.0 * task.w2 * params.dt
grad = r_uu * sol.controls + params.dt * lam[:, 6:9]  # f_u = dt [0; 0; I]
du_consistent = -grad / r_uu
du_literal = du_consistent - sol.controls  # (4.5) as printed
print(f"Fig. 3, thesis setup: J* = {sol.cost:.6g}")
print(f"  max |u*| = {np.abs(sol.controls).max():.4g} N m/s, "
      f"max |tau| = {np.abs(sol.states[:, 6:9]).max():.4g} N m")
print(f"  consistent correction at the optimum: max |du| = {np.abs(du_consistent).max():.2e}")
print(f"  printed (4.5) at the optimum:         max |du| = {np.abs(du_literal).max():.4g}")
