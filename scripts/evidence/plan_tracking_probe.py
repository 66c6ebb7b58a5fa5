"""Probe: a learner that predicts the expert's plan and tracks it (docs/imitation.md).

    python scripts/evidence/plan_tracking_probe.py TASK PLANS STEPS
    (run: reach_speed 1000 20000; output in results/plan_tracking_probe_reach_speed.txt)

The expert's own closed-loop law ``u = ubar^k + K^k (x - xbar^k)`` (4.8) tolerates action
errors of 10-30 % of the plan's RMS control (scripts/evidence/plan_sensitivity.py). So instead
of a feedback policy ``pi(x, goal, k)``, an MLP (3 x 512, SiLU) predicts the plan itself from
the episode's first observation and the phase, ``(x_start, goal, k / N) -> (xbar^k - x_start,
ubar^k, K^k)`` (39 values, inputs and outputs standardized, the 12 state and control values
weighted 4 times), fitted by Adam (lr 1e-3, cosine schedule, batches of 512) on the cached
expert plans of the first PLANS training instances; the policy then acts with that law
(clipped to the RL id's action bound by the environment). Scored on the suite's instances of
TASK as ``arm-rod dagger`` scores its learners (``dagger.evaluate_policy``: the leaderboard's
nominal episodes, ``J / J*`` and success). A pure learned policy: no model at test time.
"""
import sys
import time

import numpy as np
import torch

from arm_env.tasks import TASK_NAMES
from arm_env.train import dagger

torch.set_num_threads(1)
torch.manual_seed(0)  # the net's initial weights
if len(sys.argv) != 4 or sys.argv[1] not in TASK_NAMES or not all(
        a.isdigit() and int(a) > 0 for a in sys.argv[2:]) or int(sys.argv[3]) > 10 ** 6:
    raise SystemExit(__doc__)
task_name, n_plans, steps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
suite, episodes, refs, params = dagger.task_suite(task_name)
plans = dagger.expert_plans(task_name, n_plans, params, "results/models/dagger/plans",
                            progress=False)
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


class PlanTracker:
    """The fitted net as a policy (SB3's ``predict``): at an episode's first observation it
    predicts the whole plan from ``(x_start, goal)``, kept as ``state``; then it acts with
    the law ``ubar^k + K^k (x - xbar^k)`` (the environment clips to its action bound)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs, dtype=np.float64)
        k = round(float(obs[9]) * N)
        if state is None or (episode_start is not None and bool(np.asarray(episode_start)[0])):
            c = np.concatenate([obs[:9], obs[10:]])  # x_start and the goal: ctx(task)
            x_in = np.concatenate([np.repeat(c[None], N, 0), ph[:, None]], -1)
            with torch.no_grad():
                o = net(torch.tensor((x_in - mi) / si, dtype=torch.float32)).numpy() * so + mo
            state = (o[:, :9] + obs[:9], o[:, 9:12], o[:, 12:].reshape(N, 3, 9))
        xb, ub, K = state
        return (ub[k] + K[k] @ (obs[:9] - xb[k])).astype(np.float32), state


# scored as `arm-rod dagger` scores its learners: the leaderboard's nominal episodes
ev = dagger.evaluate_policy(PlanTracker(), suite, episodes, refs)
for ep, r, s in zip(episodes, ev["ratios"], ev["successes"]):
    print(ep["id"], f"{r:.3f}", s, flush=True)
print(task_name, n_plans, steps, "median J/J*", ev["median_ratio"], "success",
      ev["success_rate"], "diverged", ev["n_diverged"])
