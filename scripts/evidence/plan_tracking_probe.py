"""Probe: a learner that predicts the expert's plan and tracks it (docs/imitation.md).

    python scripts/evidence/plan_tracking_probe.py TASK PLANS STEPS
    (run: reach_speed 1000 20000; output in results/plan_tracking_probe_reach_speed.txt)

The expert's own closed-loop law ``u = ubar^k + K^k (x - xbar^k)`` (4.8) tolerates action
errors of 10-30 % of the plan's RMS control (scripts/evidence/plan_sensitivity.py). So instead
of a feedback policy ``pi(x, goal, k)``, an MLP (3 x 512, SiLU) predicts the plan itself from
the episode's first observation and the phase, ``(x_start, goal, k / N) -> (xbar^k - x_start,
ubar^k, K^k)`` (39 values, inputs and outputs standardized, the 12 state and control values
weighted 4 times), fitted by Adam (lr 1e-3, cosine schedule, batches of 512) on the cached
expert plans of the first PLANS training instances; the policy then acts with that law,
clipped to the RL id's 150 N·m/s. Scored on the suite's instances of TASK (nominal, ``J /
J*`` and success). A pure learned policy: no model at test time.
"""
import sys
import time

import numpy as np
import torch

from arm_env.dynamics import gripper_position, step
from arm_env.tasks import TASK_NAMES, Task
from arm_env.train.dagger import expert_plans
from arm_env.train.suite import load_suite, suite_params

torch.set_num_threads(1)
if len(sys.argv) != 4 or sys.argv[1] not in TASK_NAMES or not all(
        a.isdigit() and int(a) > 0 for a in sys.argv[2:]) or int(sys.argv[3]) > 10 ** 6:
    raise SystemExit(__doc__)
task_name, n_plans, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
suite = load_suite()
params = suite_params(suite)
plans = expert_plans(task_name, n_plans, params, "results/models/dagger/plans", progress=False)
N = params.n_steps


def ctx(task):
    return np.concatenate([np.asarray(task.x_start, float), task.goal()])


C = np.stack([ctx(p.task) for p in plans])  # (P, 16)
Xb = np.stack([p.states for p in plans])
Ub = np.stack([p.controls for p in plans])
Kb = np.stack([p.gains for p in plans])
P = len(plans)
ph = np.arange(N) / N
inp = np.concatenate([np.repeat(C[:, None], N, 1),
                      np.broadcast_to(ph[None, :, None], (P, N, 1))], -1).reshape(P * N, -1)
dX = (Xb[:, :N] - Xb[:, :1]).reshape(P * N, 9)
out = np.concatenate([dX, Ub.reshape(P * N, 3), Kb.reshape(P * N, 27)], -1)
mi, si = inp.mean(0), inp.std(0) + 1e-8
mo, so = out.mean(0), out.std(0) + 1e-8
ti = torch.tensor((inp - mi) / si, dtype=torch.float32)
to = torch.tensor((out - mo) / so, dtype=torch.float32)
w = torch.ones(out.shape[1])
w[:12] = 4.0
net = torch.nn.Sequential(torch.nn.Linear(inp.shape[1], 512), torch.nn.SiLU(),
                          torch.nn.Linear(512, 512), torch.nn.SiLU(),
                          torch.nn.Linear(512, 512), torch.nn.SiLU(),
                          torch.nn.Linear(512, out.shape[1]))
opt = torch.optim.Adam(net.parameters(), 1e-3)
sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
g = torch.Generator().manual_seed(0)
t0 = time.time()
for it in range(steps):
    idx = torch.randint(0, len(ti), (512,), generator=g)
    loss = ((net(ti[idx]) - to[idx]) ** 2 * w).mean()
    opt.zero_grad()
    loss.backward()
    opt.step()
    sched.step()
    if it % 5000 == 0:
        print(it, float(loss.detach()), f"{time.time() - t0:.0f}s", flush=True)
bound = 150.0
eps = [e for e in suite["episodes"] if e["task"]["name"] == task_name]
rat, suc = [], []
for ep in eps:
    task = Task.from_dict(ep["task"], params)
    c = ctx(task)
    x_in = np.concatenate([np.repeat(c[None], N, 0), ph[:, None]], -1)
    with torch.no_grad():
        o = net(torch.tensor((x_in - mi) / si, dtype=torch.float32)).numpy() * so + mo
    xb = o[:, :9] + np.asarray(task.x_start)
    ub = o[:, 9:12]
    K = o[:, 12:].reshape(N, 3, 9)
    x = np.asarray(task.x_start, float)
    X, U = [x], []
    for k in range(N):
        u = np.clip(ub[k] + K[k] @ (x - xb[k]), -bound, bound)
        U.append(u)
        with np.errstate(all="ignore"):
            x = step(params, x, u)
        X.append(x)
    X, U = np.array(X), np.array(U)
    with np.errstate(all="ignore"):
        J = float(np.asarray(task.total_cost(params, X[None], U[None]))[0])
    tp = task.target_point if task.target_point is not None else \
        gripper_position(params, np.asarray(task.target_state))
    d = float(np.linalg.norm(gripper_position(params, X[-1]) - np.asarray(tp)))
    rat.append(J / ep["optimal_cost"])
    suc.append(d < task.success_radius)
    print(ep["id"], f"{J / ep['optimal_cost']:.3f}", d < task.success_radius, flush=True)
print(task_name, n_plans, steps, "median J/J*", np.median(rat), "success", np.mean(suc))
