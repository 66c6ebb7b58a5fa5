"""Can a network predict the whole expert plan from the instance? A probe (docs/imitation.md).

    python scripts/evidence/plan_regression.py [--task reach_point] [--plans 1000]
        [--modes 8] [--steps 5000]

The learner sees the first observation (start state and goal vector) and outputs the expert's
plan for the instance: controls ``u*_k``, states ``x*_k`` and feedback gains ``K_k``; it then
acts ``u_k = u*_k + K_k (x_k - x*_k)``, the expert's closed-loop law (4.8) on the predicted
plan. Since the plans fall into modes (``scripts/plan_modes.py``), a gate (an MLP classifier)
picks the mode of the instance (the mode-gated learner's labels, ``mode_labels``) and the plan
regressor (an MLP) takes the mode as a one-hot input. Each of the three blocks is
standardized and reduced to its ``--components`` leading principal components; the loss is
the standardized reconstruction error plus the gate's cross-entropy. Trained on the cached
plans of ``arm-rod dagger`` (``results/models/dagger/plans/``; a tenth held out to report the
validation loss and the gate's accuracy), evaluated like the imitation runs: the suite's
instances of the task, nominal track, median ``J / J*`` and success.

Prints the fraction of variance the components leave out, the losses, the gate's held-out
accuracy and the evaluation. ``--modes 1``: no gate (one regressor for all plans).
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np


def main() -> int:
    import torch

    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger
    from arm_env.train.modes import mode_labels
    from arm_env.train.suite import suite_params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="reach_point", choices=TASK_NAMES)
    ap.add_argument("--plans", type=int, default=1000)
    ap.add_argument("--modes", type=int, default=8)
    ap.add_argument("--components", type=int, default=48)
    ap.add_argument("--width", type=int, default=256)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--cache", default="results/models/dagger/plans")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    cfg = dagger.ImitationConfig(task=args.task)
    suite, episodes = dagger.suite_instances(cfg)
    refs = dagger.references_for(suite, episodes)
    params = suite_params(suite)
    plans = dagger.expert_plans(args.task, args.plans, params, args.cache, progress=False)
    n = params.n_steps
    x = np.array([np.concatenate([p.states[0], p.task.goal()]) for p in plans])
    x_mean, x_std = x.mean(0), x.std(0)
    x_std[x_std < 1e-12] = 1.0
    blocks = [np.array([p.controls.reshape(-1) for p in plans]),
              np.array([p.states[:n].reshape(-1) for p in plans]),
              np.array([p.gains.reshape(-1) for p in plans])]
    bases: list[tuple[np.ndarray, ...]] = []
    for name, b in zip(("controls", "states", "gains"), blocks):
        mean, std = b.mean(0), b.std(0)
        std[std < 1e-12] = 1.0
        _, sv, vt = np.linalg.svd((b - mean) / std, full_matrices=False)
        k = min(args.components, len(sv))
        bases.append((mean, std, vt[:k], sv[:k] / np.sqrt(len(b))))
        print(f"{name}: {args.components} components leave "
              f"{1 - (sv[:k] ** 2).sum() / (sv ** 2).sum():.2e} of the variance")
    coef = np.concatenate([((b - m) / s) @ v.T / sc for b, (m, s, v, sc) in zip(blocks, bases)],
                          axis=1)
    weight = torch.tensor(np.concatenate([sc ** 2 / (sc ** 2).sum() for *_, sc in bases]),
                          dtype=torch.float32)
    labels, n_modes = mode_labels(np.stack([p.states for p in plans]), args.modes, seed=0)
    print("mode sizes", np.bincount(labels, minlength=n_modes).tolist())
    perm = rng.permutation(len(plans))
    val, train = perm[:max(1, len(plans) // 10)], perm[max(1, len(plans) // 10):]
    z = torch.tensor((x - x_mean) / x_std, dtype=torch.float32)
    onehot = torch.nn.functional.one_hot(torch.tensor(labels, dtype=torch.long),
                                         n_modes).float()
    target = torch.tensor(coef, dtype=torch.float32)
    lab = torch.tensor(labels, dtype=torch.long)

    def mlp(i: int, o: int) -> Any:
        return torch.nn.Sequential(torch.nn.Linear(i, args.width), torch.nn.Tanh(),
                                   torch.nn.Linear(args.width, args.width), torch.nn.Tanh(),
                                   torch.nn.Linear(args.width, o))

    gate, net = mlp(z.shape[1], n_modes), mlp(z.shape[1] + n_modes, coef.shape[1])
    opt = torch.optim.Adam([*gate.parameters(), *net.parameters()], lr=1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, args.steps)

    def losses(idx: Any) -> tuple[Any, Any]:
        rec = (weight * (net(torch.cat([z[idx], onehot[idx]], 1)) - target[idx]) ** 2)
        return rec.sum(1).mean(), torch.nn.functional.cross_entropy(gate(z[idx]), lab[idx])

    t0 = time.perf_counter()
    for _ in range(args.steps):
        idx = torch.tensor(rng.choice(train, size=min(256, len(train)), replace=False))
        rec, ce = losses(idx)
        opt.zero_grad()
        (rec + ce).backward()
        opt.step()
        sched.step()
    with torch.no_grad():
        tr_rec, _ = losses(torch.tensor(train))
        va_rec, _ = losses(torch.tensor(val))
        acc = (gate(z[val]).argmax(1) == lab[val]).float().mean().item()
    print(f"fit {time.perf_counter() - t0:.0f} s: reconstruction loss train {tr_rec:.3g}, "
          f"held out {va_rec:.3g} (predicting the mean: 3), gate accuracy held out "
          f"{100 * acc:.0f} %")

    def plan_of(obs: np.ndarray) -> tuple[np.ndarray, ...]:
        zz = torch.tensor(((np.r_[obs[:9], obs[10:]] - x_mean) / x_std)[None],
                          dtype=torch.float32)
        with torch.no_grad():
            mode = gate(zz).argmax(1)
            c = net(torch.cat([zz, torch.nn.functional.one_hot(mode, n_modes).float()],
                              1)).numpy()[0].astype(np.float64)
        out, i = [], 0
        for mean, std, v, sc in bases:
            out.append((c[i:i + len(sc)] * sc) @ v * std + mean)
            i += len(sc)
        return out[0].reshape(n, 3), out[1].reshape(n, 9), out[2].reshape(n, 3, 9)

    class PlanPolicy:
        """The predicted plan's closed-loop law; SB3's ``predict`` with the plan as state."""

        def predict(self, obs: np.ndarray, state: Any = None, episode_start: Any = None,
                    deterministic: bool = True) -> tuple[np.ndarray, Any]:
            obs = np.asarray(obs, dtype=np.float64)
            if state is None or (episode_start is not None and np.any(episode_start)):
                state = plan_of(obs)
            u, xs, gains = state
            k = min(int(round(obs[9] * n)), n - 1)
            return (u[k] + gains[k] @ (obs[:9] - xs[k])).astype(np.float32), state

    ev = dagger.evaluate_policy(PlanPolicy(), suite, episodes, refs)
    lo, hi = ev["median_ratio_ci"]
    print(f"{args.task}, {args.plans} plans, {n_modes} modes: median J/J* "
          f"{ev['median_ratio']:.3g} [{lo:.3g}, {hi:.3g}], success "
          f"{100 * ev['success_rate']:.0f} % on {len(episodes)} suite instances")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
