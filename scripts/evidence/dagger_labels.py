"""Where DAgger's labels differ from the learner: a probe (docs/imitation.md).

    python scripts/evidence/dagger_labels.py [--model results/models/dagger/reach_point/\
mbcs-md-1000-s0.pt] [--task reach_point] [--pool 4000] [--first 1000] [--episodes 30]

Runs the learner alone (DAgger with ``beta = 0``, :func:`arm_env.train.dagger.label_episode`,
the labeller's default settings) from the start of training instances ``first ..
first + episodes - 1`` (instances the model was not trained on when ``first`` is past its
plans), and prints per stretch of the horizon the medians of ``|label - learner's action|``,
``|label - plan control|``, ``|plan control|`` (N·m/s) and ``|x - x*|`` (the visited state's
distance to the instance's expert plan, over the 9 state entries), and how many episodes
ended before the horizon (a refused or diverged state).
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> int:
    from arm_env.registration import RL_ACTION_BOUNDS
    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger
    from arm_env.train.bc import BCPolicy
    from arm_env.train.labeller import DEFAULT_MAX_ITER, DEFAULT_REFUSE_FACTOR
    from arm_env.train.suite import load_suite, suite_params

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="results/models/dagger/reach_point/mbcs-md-1000-s0.pt")
    ap.add_argument("--task", default="reach_point", choices=TASK_NAMES)
    ap.add_argument("--pool", type=int, default=4000)
    ap.add_argument("--first", type=int, default=1000)
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--cache", default="results/models/dagger/plans")
    args = ap.parse_args()
    if not 0 <= args.first < args.first + args.episodes <= args.pool:
        raise SystemExit("need 0 <= first < first + episodes <= pool")

    params = suite_params(load_suite(dagger.ImitationConfig().suite))
    plans = dagger.expert_plans(args.task, args.pool, params, args.cache, progress=False)
    model = BCPolicy.load(args.model)

    class Recorded:
        """The model, keeping the actions it returns (with beta = 0, those executed)."""

        def __init__(self) -> None:
            self.actions: list[np.ndarray] = []

        def predict(self, obs, state=None, episode_start=None):
            a, state = model.predict(obs, state=state, episode_start=episode_start)
            self.actions.append(np.asarray(a, dtype=np.float64))
            return a, state

    kw = {"max_iter": DEFAULT_MAX_ITER, "refuse_factor": DEFAULT_REFUSE_FACTOR}
    rows, early = [], 0
    for i in range(args.first, args.first + args.episodes):
        learner = Recorded()
        job = dagger.LabelJob(plans[i], params, kw, float(RL_ACTION_BOUNDS[args.task]),
                              "dagger", (0, i), policy=learner, beta=0.0)
        obs, labels = dagger.label_episode(job)[:2]
        n = len(obs)
        early += n < params.n_steps
        u_star = plans[i].controls[:n]
        rows.append(np.c_[np.arange(n),
                          np.linalg.norm(labels - np.array(learner.actions[:n]), axis=1),
                          np.linalg.norm(labels - u_star, axis=1),
                          np.linalg.norm(u_star, axis=1),
                          np.linalg.norm(obs[:, :9] - plans[i].states[:n], axis=1)])
    data = np.concatenate(rows)
    n_steps = params.n_steps
    print(f"{args.model}, {args.episodes} episodes from instance {args.first}: {early} ended "
          "before the horizon")
    for lo, hi in ((0, 25), (25, 50), (50, 75), (75, 90), (90, n_steps)):
        part = data[(data[:, 0] >= lo) & (data[:, 0] < hi)]
        med = np.median(part[:, 1:], axis=0)
        print(f"steps {lo}-{hi - 1}: |label - learner| {med[0]:.3g}, |label - u*| "
              f"{med[1]:.3g}, |u*| {med[2]:.3g}, |x - x*| {med[3]:.3g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
