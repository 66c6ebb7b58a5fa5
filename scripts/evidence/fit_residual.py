"""Is a mode-gated learner short of its data or of its fit? Its action errors on its own
training plans against those on unseen plans (docs/imitation.md).

    python scripts/evidence/fit_residual.py --model results/models/dagger/reach_speed/\
mbcs-n4000LRa-4000-s0.pt --task reach_speed --pool 4000 --demos 4000 --seed 0
        [--modes 8] [--out results/fit_residual.md]

On every state ``xbar^k`` of a plan the learner's action (the goal observation of that state,
the mode one-hot held) is compared with the plan's control, ``|pi(xbar^k) - ubar^k| /
|RMS(ubar)|`` (as ``plan_sensitivity.py`` measures it), on

* **training plans**: the plans the model was fitted on, with the k-means mode the fit saw
  (recomputed as ``arm-rod dagger`` computed it, so ``--pool``, ``--demos``, ``--seed`` and
  ``--modes`` must be the run's, and the cached plans those it was fitted on; a warning when
  that mode is the plan's best on fewer than half of them), and with the mode of the
  smallest errors;
* **unseen plans**: the expert plans of the suite's instances of the task, with the mode
  whose centre is nearest the plan's path (the expert's mode), and with the mode whose
  errors are the smallest (the best any gate could pick for that plan).

Printed: the median error over all steps and over stretches of the horizon, overall and per
mode (how many training plans a mode has against how well its unseen plans are learnt), and
per unseen instance with the model's own cost and success there.
Training errors as large as the unseen ones say the fit (capacity, steps) is the limit; small
training errors with large unseen ones say the data are.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

STRETCHES = (("all steps", 0.0, 1.0), ("first tenth", 0.0, 0.1), ("middle fifth", 0.4, 0.6),
             ("last tenth", 0.9, 1.0))


def plan_errors(policy, plans, modes, params) -> np.ndarray:
    """``(n_plans, N)`` relative errors, mode ``modes[i]`` held along plan ``i``."""
    import torch

    n_steps = params.n_steps
    k = np.arange(n_steps)
    obs = np.concatenate([np.concatenate([p.states[:n_steps], (k / n_steps)[:, None],
                                          np.repeat(p.task.goal()[None], n_steps, 0)], 1)
                          for p in plans]).astype(np.float32)
    x = np.concatenate([obs, policy.gate.one_hot(np.repeat(modes, n_steps))], 1)
    with torch.no_grad():
        out = policy.net(torch.from_numpy(((x - policy.obs_mean) / policy.obs_std)
                                          .astype(np.float32))).numpy()
    act = np.clip(out * policy.act_std + policy.act_mean, policy.action_low, policy.action_high)
    ub = np.concatenate([np.asarray(p.controls, np.float64) for p in plans])
    scale = np.concatenate([np.full(n_steps, np.linalg.norm(np.sqrt(
        (np.asarray(p.controls) ** 2).mean(0)))) for p in plans])
    return (np.linalg.norm(act - ub, axis=1) / scale).reshape(len(plans), n_steps)


def summary(errors: np.ndarray) -> list[str]:
    n = errors.shape[1]
    return [f"{np.median(errors[:, int(a * n):max(int(b * n), int(a * n) + 1)]):.3g}"
            for _, a, b in STRETCHES]


def main() -> int:
    from arm_env.tasks import TASK_NAMES, Task
    from arm_env.train import dagger
    from arm_env.train.common import write_text
    from arm_env.train.modes import nearest_mode

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--task", default="reach_speed", choices=TASK_NAMES)
    ap.add_argument("--pool", type=int, default=4000)
    ap.add_argument("--demos", type=int, default=4000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--modes", type=int, default=8)
    ap.add_argument("--cache", default="results/models/dagger/plans")
    ap.add_argument("--out", default=None, help="also write the table here (markdown)")
    args = ap.parse_args()
    for name in ("pool", "demos", "modes"):
        if not 1 <= getattr(args, name) <= 100_000:
            ap.error(f"--{name} must be in [1, 100000]")

    try:
        policy = dagger.load_gated(args.model)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    suite, episodes, refs, params = dagger.task_suite(args.task)
    try:
        train, labels, centres = dagger.run_modes(policy, args.task, args.pool, args.demos,
                                                 args.seed, args.modes, params, args.cache)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    m = len(centres)
    train_modes = np.stack([plan_errors(policy, train, np.full(len(train), c), params)
                            for c in range(m)])  # (modes, plans, N)
    train_err = train_modes[labels, np.arange(len(train))]
    train_best = np.median(train_modes, axis=2).argmin(0)

    suite_tasks = [Task.from_dict(ep["task"], params) for ep in episodes]
    unseen = [dagger.solve_plan((t, params)) for t in suite_tasks]
    expert = np.array([nearest_mode(centres, p.states)[0] for p in unseen])
    per_mode = np.stack([plan_errors(policy, unseen, np.full(len(unseen), c), params)
                         for c in range(m)])  # (modes, plans, N)
    best = np.median(per_mode, axis=2).argmin(0)
    unseen_err = per_mode[expert, np.arange(len(unseen))]
    rows = [("training plans, the fit's mode", len(train), train_err),
            ("training plans, the best mode", len(train),
             train_modes[train_best, np.arange(len(train))]),
            ("unseen (suite) plans, the expert's mode", len(unseen), unseen_err),
            ("unseen (suite) plans, the best mode", len(unseen),
             per_mode[best, np.arange(len(unseen))])]
    lines = [f"# Fit residual: {Path(args.model).name} on {args.task}", "",
             f"Command: `python scripts/evidence/fit_residual.py --model {args.model} --task "
             f"{args.task} --pool {args.pool} --demos {args.demos} --seed {args.seed} "
             f"--modes {args.modes}`", "",
             "Median of `|pi(xbar^k) - ubar^k| / |RMS(ubar)|` over the plans' states "
             f"({params.n_steps} steps per plan, the mode held along each plan).", "",
             "| plans | n | " + " | ".join(s[0] for s in STRETCHES) + " |",
             "|---|---:|" + "---:|" * len(STRETCHES)]
    for name, n, err in rows:
        lines.append(f"| {name} | {n} | " + " | ".join(summary(err)) + " |")
    lines += ["", "Per mode (the fit's k-means modes; unseen plans by the expert's mode):", "",
              "| mode | training plans | training: all steps | last tenth | unseen plans | "
              "unseen: all steps | last tenth |", "|---:|---:|---:|---:|---:|---:|---:|"]
    for c in range(m):
        tr, un = train_err[labels == c], unseen_err[expert == c]
        cells = summary(tr)[::3] if len(tr) else ["-", "-"]
        ucells = summary(un)[::3] if len(un) else ["-", "-"]
        lines.append(f"| {c} | {len(tr)} | {cells[0]} | {cells[1]} | {len(un)} | "
                     f"{ucells[0]} | {ucells[1]} |")
    ev = dagger.evaluate_policy(policy, suite, episodes, refs)
    sizes = np.bincount(labels, minlength=m)
    lines += ["", "Per unseen instance: the expert plan's mode and its training plans, the "
              "residual, and the model's own episode (its gate, nominal track):", "",
              "| instance | mode | its training plans | all steps | last tenth | J/J* | "
              "success |", "|---|---:|---:|---:|---:|---:|---|"]
    for i, ep in enumerate(episodes):
        cells = summary(unseen_err[i:i + 1])[::3]
        lines.append(f"| {ep['id']} | {expert[i]} | {sizes[expert[i]]} | {cells[0]} | "
                     f"{cells[1]} | {ev['ratios'][i]:.3g} | {ev['successes'][i]} |")
    agree = float(np.mean(train_best == labels))
    lines += ["", f"The expert's mode is the plan's best mode on "
              f"{int((best == expert).sum())} of {len(unseen)} unseen plans; the fit's mode "
              f"on {100 * agree:.0f} % of the training plans."]
    if agree < 0.5:
        lines += ["", "**Warning**: the recomputed k-means modes are mostly not the training "
                  "plans' best: they are probably not the run's (other plans in the cache, "
                  "or other settings); the first row is then not the fit's residual."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
