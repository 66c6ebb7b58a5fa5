"""What one action error costs at each step of the expert's plans: ``Q_uu`` (docs/imitation.md).

    python scripts/evidence/action_hessians.py [--plans 100] [--out results/action_hessians.md]

For the first ``--plans`` training plans of each task (the imitation runs' cached expert
plans, solved where missing) the backward pass along the plan gives every step's ``Q_uu``
(:func:`arm_env.baselines.riccati.action_hessians`): an error ``du`` in the control of step
``k`` costs ``du' Q_uu du / 2`` to second order when the later controls follow the plan's
feedback law. The table gives the median over plans of ``tr(Q_uu) / 3`` in units of the
effort's own curvature ``r_uu = 2 w2 dt`` (1: the error costs only its effort, the later
steps undo the rest), at a few steps, and the share of the summed weight in the last three
steps: where a cost-weighted imitation loss would put its weight.
"""

from __future__ import annotations

import argparse

import numpy as np

STEPS = (0, 25, 50, 75, 90, 95, 97, 98, 99)


def main() -> int:
    from arm_env.baselines.riccati import action_hessians
    from arm_env.kernels import effort_hessian
    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger
    from arm_env.train.common import write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plans", type=int, default=100, help="plans per task (default 100)")
    ap.add_argument("--cache", default="results/models/dagger/plans",
                    help="the imitation runs' plan cache")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()
    if not 1 <= args.plans <= 100_000:
        ap.error(f"--plans must be in [1, 100000], got {args.plans}")
    params = dagger.task_suite("reach_point")[3]  # the suite's dt and horizon, every task's
    head = ["task", "plans"] + [f"k = {k}" for k in STEPS] + ["share in the last 3 steps"]
    lines = ["# What one action error costs along the expert's plans", "",
             f"Command: `python scripts/evidence/action_hessians.py --plans {args.plans}`", "",
             "Median over the plans of `tr(Q_uu) / 3` at step `k` of `N = "
             f"{params.n_steps}`, in units of the effort's curvature `r_uu = 2 w2 dt`.", "",
             "| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    for name in TASK_NAMES:
        plans = dagger.expert_plans(name, args.plans, params, args.cache, progress=False)
        tr = []
        for p in plans:
            quu = action_hessians(p.states, p.controls, p.task, params)
            r_uu = effort_hessian(p.task.running_spec, params.dt)
            tr.append(np.trace(quu, axis1=1, axis2=2) / 3.0 / r_uu)
        tr = np.asarray(tr)
        med = np.median(tr, axis=0)
        share = float(np.median(tr[:, -3:].sum(1) / tr.sum(1)))
        cells = [name, str(len(plans))] + [f"{med[k]:.4g}" for k in STEPS] + [f"{share:.3f}"]
        lines.append("| " + " | ".join(cells) + " |")
        print(" ".join(cells), flush=True)
    if args.out:
        write_text(args.out, "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
