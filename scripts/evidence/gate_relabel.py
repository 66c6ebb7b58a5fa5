"""Does a gate that learns the policy's own best mode beat the plans' k-means mode? A probe.

    python scripts/evidence/gate_relabel.py --model results/models/dagger/obstacle/\
mbcs-n4000L-4000-s1.pt [--task obstacle] [--pool 4000] [--instances 1000] [--seed 1]
        [--save results/models/dagger/obstacle/mbcs-n4000L-relabel-4000-s1.pt]
        [--out results/gate_relabel_obstacle_s1.md]

The mode-gated learner's gate (``arm-rod dagger --methods mbcs``) is fitted to the k-means
mode of each training plan's path; where the k-means boundaries cut a continuous family of
paths the gate cannot predict them (``scripts/evidence/gate_accuracy.py``), and where it errs
on a real boundary the episode can fail. This probe keeps the model's per-mode policy and
refits only its gate: on the first ``--instances`` training instances (the model's own
plans' tasks) it runs the policy with every mode forced (nominal track, as the leaderboard
does), labels each instance with the mode of the lowest ``J`` and fits a new gate to those
labels (:func:`arm_env.train.dagger.relabel_gate`, what ``arm-rod dagger --gate-relabel``
does after the fit), and scores the model with the old
and the new gate on the suite's instances of the task. ``--save`` writes the model with the
new gate (a :class:`arm_env.train.bc.BCPolicy` file).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> int:
    from arm_env.tasks import TASK_NAMES
    from arm_env.train import dagger
    from arm_env.train.common import write_text

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True)
    ap.add_argument("--task", default="obstacle", choices=TASK_NAMES)
    ap.add_argument("--pool", type=int, default=4000)
    ap.add_argument("--instances", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1, help="the gate's fit seed")
    ap.add_argument("--cache", default="results/models/dagger/plans")
    ap.add_argument("--save", default=None, help="write the model with the new gate here")
    ap.add_argument("--out", default=None, help="also write the summary here (markdown)")
    args = ap.parse_args()
    if not 0 < args.instances <= args.pool:
        raise SystemExit("need 0 < --instances <= --pool")

    try:
        policy = dagger.load_gated(args.model)
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    old_gate = policy.gate
    suite, episodes, refs, params = dagger.task_suite(args.task)
    plans = dagger.expert_plans(args.task, args.pool, params, args.cache, progress=False)
    new_gate, info = dagger.relabel_gate(policy, plans[:args.instances], params, suite["env"],
                                         args.seed, old_gate.hidden, progress=True)
    before = dagger.evaluate_policy(policy, suite, episodes, refs)
    policy.gate = new_gate
    after = dagger.evaluate_policy(policy, suite, episodes, refs)
    if args.save:
        policy.save(args.save)
    lines = [
        f"# Gate relabelled by the policy's own best mode: {Path(args.model).name} on "
        f"{args.task}", "",
        f"Command: `python scripts/evidence/gate_relabel.py --model {args.model} --task "
        f"{args.task} --pool {args.pool} --instances {args.instances} --seed {args.seed}`", "",
        f"- {args.instances} training instances x {old_gate.n_modes} forced modes "
        f"({info['gate_rollouts']} episodes) rolled out and the gate refitted in "
        f"{info['gate_relabel_s']:.0f} s; the old gate picked the best mode on "
        f"{info['gate_agree']} of them",
        f"- suite ({len(episodes)} instances, nominal): old gate median J/J* "
        f"{before['median_ratio']:.3f}, success {100 * before['success_rate']:.0f} %; "
        f"relabelled gate median J/J* {after['median_ratio']:.3f}, success "
        f"{100 * after['success_rate']:.0f} %",
        "", "| instance | old gate J/J* | relabelled gate J/J* |", "|---|---|---|"]
    for ep, a, b, sa, sb in zip(episodes, before["ratios"], after["ratios"],
                                before["successes"], after["successes"]):
        lines.append(f"| {ep['id']} | {a:.3g}{'' if sa else ' (fail)'} | "
                     f"{b:.3g}{'' if sb else ' (fail)'} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
