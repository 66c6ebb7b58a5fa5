r"""Imitation of the iLQR expert that closes on the optimum: BC over N, DART, DAgger, mode-gated BC.

``arm-rod dagger --task reach_point`` (``--quick``: seconds; docs/imitation.md)

All the learners fit the same policy, an MLP from the goal observation (state, phase
``k / N``, goal; docs/benchmark.md#rl-ready-ids) to the torque rate ``u`` [N·m/s] at
``dt = 1e-2``, saved as a :class:`arm_env.train.bc.BCPolicy` file (tensors and JSON only,
read with ``torch.load(weights_only=True)``), so ``arm-rod leaderboard --policy NAME=FILE``
scores it. They differ in the states they are trained on (and the mode-gated one in its input):

* **BC** (the curve over ``N``): the states of ``N`` expert plans per task and their
  controls (the expert's closed-loop episodes on the nominal problem are its plans);
* **DART** (Laskey et al. 2017): expert episodes with Gaussian noise injected into the
  executed action, its covariance the current learner's error covariance on the expert's
  labels (scaled by ``--dart-scale``), re-estimated each iteration; every visited state is
  labelled with the expert's noise-free action there;
* **DAgger** (Ross, Gordon and Bagnell 2011): round ``r`` runs the mixture that executes the
  expert's action with probability ``beta_r = beta_decay ** r`` and the learner's otherwise
  (round 0 is the BC data), labels every visited state with the expert's action, aggregates
  and retrains;
* **mode-gated BC** (``mbcs``): BC + Sobolev on the plans' states with their plan's mode
  appended (one-hot), and a gate that picks the mode from the episode's first observation
  (:mod:`arm_env.train.modes`; the plans fall into modes, docs/imitation.md);
  ``--gate-relabel`` refits the gate to the mode whose policy does best from each training
  instance's start (every mode rolled out);
* **mode-gated DAgger** (``mdagger``): DAgger from the mode-gated learner on ``init_demos``
  plans: the learner (its gate included) drives, the visited states get the expert's labels
  and the mode of the instance's expert plan (its nearest mode centre), and the gate and the
  policy are refit on the aggregate each round.

The expert's action at a visited state is :class:`arm_env.train.labeller.Labeller`'s: the
remaining-horizon problem re-solved from that state, warm-started by the closed-loop
continuation of the current plan (issue 9: the nearest plan's linear law gave huge labels far
from the plan). Each re-solve counts as one expert label; the expert plans of the training
instances (``solve_expert``, the wide search of ``J*``) are counted apart.

Training instances come from ``sample_task(task, default_rng([POOL_SEED, t, i]))`` (the
suite's draws use base seed 20 261 215; disjoint). Evaluation: the task's instances of suite
v3 (``train/eval_suite_v3.json``, ``J*`` stored) through the leaderboard's own
:func:`arm_env.train.evaluation.run_episode` on the nominal track, aggregated with
:mod:`arm_env.train.metrics` (geometric median ``J / J*``, success, stratified bootstrap).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import (
    float_arg,
    int_arg,
    limit_threads,
    repo_path,
    script_main,
    write_json,
)

POOL_SEED = 9_000
"""Base seed of the training instances (``default_rng([POOL_SEED + pool_seed, t, i])``)."""
METHODS = ("bc", "bcs", "dart", "dagger", "mbcs", "mdagger")
"""``bc``: plain BC; ``bcs``: BC with the Sobolev term on the gains; ``dart``, ``dagger``:
from ``bcs`` on ``init_demos`` plans (with the Sobolev term when ``gain_weight > 0``);
``mbcs``: ``bcs`` given the mode of the plan, picked per episode by a gate
(:mod:`arm_env.train.modes`); ``mdagger``: DAgger from ``mbcs`` on ``init_demos`` plans."""
SOBOLEV_BATCH = 64
"""Samples of each minibatch whose Jacobian enters the Sobolev term."""
CACHE_FORMAT = "arm-rod-dagger-plans-v1"


# ---------------------------------------------------------------------- configuration
@dataclasses.dataclass
class ImitationConfig:
    """Settings of one imitation run (one task; every field checked by :meth:`validate`).

    Attributes:
        task: task name (:data:`arm_env.tasks.TASK_NAMES`).
        methods: which of :data:`METHODS` to run.
        demos: the BC curve's numbers of demonstrations (expert plans) per task.
        sobolev_demos: those of the BC + Sobolev curve (``None``: ``demos``).
        pool: training instances with an expert plan (>= every count used).
        seeds: training seeds (network initialization, minibatches, the demonstrations'
            subset: seed ``s`` of BC-``N`` takes plans ``s N .. s N + N - 1`` mod ``pool``).
        init_demos: demonstrations of round 0 of DAgger and of DART's first learner (the
            ``bcs`` model on that many plans).
        rounds: DAgger rounds after round 0.
        dart_rounds: DART iterations (noisy collection and refit) after its first learner.
        episodes: episodes labelled per round / iteration.
        beta_decay: DAgger's ``beta_r = beta_decay ** r`` (round ``r >= 1``).
        dart_scale: DART's noise covariance as a multiple of the learner's error covariance.
        hidden: MLP hidden widths.
        steps: Adam steps per training (fixed, whatever the data size).
        batch_size, lr: minibatch size and Adam's learning rate.
        max_iter: iLQR iterations per label (:class:`~arm_env.train.labeller.Labeller`).
        gain_weight: weight of the Sobolev term on the expert's gains (:func:`fit`; 0: off)
            for ``bcs``, ``dart``, ``dagger`` and ``mbcs``.
        modes: ``mbcs``: k of the k-means that labels the plans' modes (at most the number
            of plans).
        late_labels: ``mbcs``: after the fit (and the gate's relabelling), run the learner on
            this many of its training instances, label its states from phase ``late_from``
            on with the expert's re-solve (:func:`late_labels`), refit on the plans and these
            labels and record that model as ``mbcs-late`` (0: off).
        late_from: the phase ``k / N`` from which :func:`late_labels` labels.
        features: ``"none"`` (the MLP reads the standardized observation),
            ``"kinematic"`` (also the gripper, its velocity and their errors to the goal) or
            ``"time_to_go"`` (also ``1 / t`` and ``log t / log N`` of the steps left ``t``)
            or ``"terminal"`` (those two and the gripper's predicted miss at the horizon's
            end, scaled by the time left) or ``"terminal_accel"`` (also the angular
            acceleration (2.4) and the miss with it held): :mod:`arm_env.train.features`.
        refuse_factor: the labeller refuses states whose remaining optimal cost exceeds this
            many times ``J*`` (the episode's labelling stops there).
        expert_norm: DAgger/DART standardize with the initial plans' moments (:func:`fit`'s
            ``norm_rows``) instead of the aggregate's.
        grow_steps: DAgger/DART fit with ``steps`` times the aggregate's size over the initial
            data's (the same number of passes over the data as the initial fit), not a
            fixed ``steps``.
        gate_relabel: ``mbcs``: refit the gate to the policy's own best mode on its training
            instances (:func:`relabel_gate`) instead of the plans' k-means modes.
        tag: a variant's name: the records' methods become ``<method>-<tag>``, the models
            ``<method>-<tag>-...``, the record ``<task>-<tag>.json``.
        suite: the evaluation suite (its instances of ``task``).
        eval_episodes: evaluate on at most this many of them (``None``: all).
        out: folder of the models and the run's JSON record.
        cache: folder of the expert plans of the training instances (reused by reruns).
        backend: where the expert plans and a round's labelled episodes run: ``"serial"``
            (this process) or ``"ray"`` (independent Ray tasks,
            :mod:`arm_env.train.parallel`); the same records either way.
        workers: Ray CPUs of a local instance.
        address: a Ray cluster to join instead (``None``: local).
        progress: tqdm bars.
    """

    task: str = "reach_point"
    methods: tuple[str, ...] = METHODS
    demos: tuple[int, ...] = (10, 50, 200)
    sobolev_demos: tuple[int, ...] | None = None
    pool: int = 200
    seeds: tuple[int, ...] = (0, 1)
    init_demos: int = 200
    rounds: int = 4
    dart_rounds: int = 2
    episodes: int = 50
    beta_decay: float = 0.5
    dart_scale: float = 1.0
    hidden: tuple[int, ...] = (256, 256)
    steps: int = 3000
    batch_size: int = 512
    lr: float = 1e-3
    max_iter: int = 50
    gain_weight: float = 1.0
    final_weight: float = 1.0
    final_steps: int = 1
    late_labels: int = 0
    late_from: float = 0.8
    modes: int = 8
    features: str = "none"
    refuse_factor: float = 100.0
    expert_norm: bool = False
    grow_steps: bool = False
    gate_relabel: bool = False
    tag: str = ""
    suite: str = "train/eval_suite_v3.json"
    eval_episodes: int | None = None
    out: str = "results/models/dagger"
    cache: str = "results/models/dagger/plans"
    backend: str = "serial"
    workers: int = 2
    address: str | None = None
    progress: bool = True

    @classmethod
    def quick(cls, **overrides: Any) -> ImitationConfig:
        """Seconds: 4 plans, 1 seed, 2 DAgger rounds of 2 episodes, a tiny network."""
        return cls(**{**QUICK, **overrides})

    def validate(self) -> ImitationConfig:
        """Raise ``ValueError`` naming the first setting out of range; return ``self``."""
        from arm_env.tasks import TASK_NAMES

        def integer(name: str, value: Any, low: int, high: int = 10**7) -> None:
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                    or not low <= value <= high:
                raise ValueError(f"imitation setting {name} must be an integer in "
                                 f"[{low}, {high}], got {value!r}")

        def number(name: str, lo: float, hi: float, lo_open: bool = False) -> None:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or \
                    not math.isfinite(v) or v > hi or (v <= lo if lo_open else v < lo):
                raise ValueError(f"imitation setting {name} must be a finite number in "
                                 f"{'(' if lo_open else '['}{lo:g}, {hi:g}], got {v!r}")

        if self.task not in TASK_NAMES:
            raise ValueError(f"unknown task {self.task!r}; choose from {list(TASK_NAMES)}")
        if not self.methods or any(m not in METHODS for m in self.methods):
            raise ValueError(f"methods must be a non-empty subset of {list(METHODS)}, got "
                             f"{self.methods!r}")
        if not self.demos:
            raise ValueError("demos must list at least one number of demonstrations")
        for n in self.demos:
            integer("demos", n, 1, self.pool)
        for n in self.sobolev_demos or ():
            integer("sobolev_demos", n, 1, self.pool)
        if not self.seeds:
            raise ValueError("seeds must list at least one seed")
        for s in self.seeds:
            integer("seeds", s, 0, 10**6)
        integer("pool", self.pool, 1, 100_000)
        integer("init_demos", self.init_demos, 1, self.pool)
        integer("rounds", self.rounds, 0, 100)
        integer("dart_rounds", self.dart_rounds, 0, 100)
        integer("episodes", self.episodes, 1, 100_000)
        integer("steps", self.steps, 1, 10**7)
        integer("batch_size", self.batch_size, 1, 10**6)
        integer("max_iter", self.max_iter, 1, 10_000)
        integer("modes", self.modes, 1, 1000)
        if self.eval_episodes is not None:
            integer("eval_episodes", self.eval_episodes, 1, 100_000)
        if not self.hidden:
            raise ValueError("hidden must list at least one layer width")
        for w in self.hidden:
            integer("hidden", w, 1, 65_536)
        number("beta_decay", 0.0, 1.0)
        number("dart_scale", 0.0, 1e6)
        number("gain_weight", 0.0, 1e6)
        number("final_weight", 0.0, 1e6, lo_open=True)
        integer("final_steps", self.final_steps, 1, 100_000)
        integer("late_labels", self.late_labels, 0, 10_000_000)
        number("late_from", 0.0, 0.99)
        number("refuse_factor", 1.0, 1e12, lo_open=True)
        if not isinstance(self.tag, str) or not all(c.isalnum() or c in "_." for c in
                                                    self.tag):
            raise ValueError(f"imitation setting tag must be letters, digits, '_' or '.', "
                             f"got {self.tag!r}")
        for flag in ("expert_norm", "grow_steps", "gate_relabel"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"imitation setting {flag} must be a bool, got "
                                 f"{getattr(self, flag)!r}")
        number("lr", 0.0, 1.0, lo_open=True)
        from arm_env.train.features import FEATURE_KINDS, POINT_GOAL_KINDS

        if self.features not in FEATURE_KINDS:
            raise ValueError(f"imitation setting features must be one of {list(FEATURE_KINDS)}, "
                             f"got {self.features!r}")
        if self.features in POINT_GOAL_KINDS and self.task == "reach_state":
            raise ValueError(f"imitation setting features={self.features!r} needs a point "
                             f"goal; reach_state's goal is a state (use 'time_to_go')")
        from arm_env.train.parallel import BACKENDS

        if self.backend not in BACKENDS:
            raise ValueError(f"imitation setting backend must be one of {list(BACKENDS)}, got "
                             f"{self.backend!r}")
        integer("workers", self.workers, 1, 1024)
        if self.address is not None and not isinstance(self.address, str):
            raise ValueError(f"imitation setting address must be a string, got "
                             f"{self.address!r}")
        return self


QUICK: dict[str, Any] = {"demos": (2, 4), "pool": 4, "seeds": (0,), "init_demos": 2,
                         "rounds": 2, "dart_rounds": 1, "episodes": 2, "hidden": (32, 32),
                         "steps": 60, "batch_size": 128, "max_iter": 20, "eval_episodes": 2,
                         "modes": 2}
"""Settings of :meth:`ImitationConfig.quick` (``--quick``); explicit flags win."""


# ---------------------------------------------------------------------- instances and plans
def training_tasks(task: str, n: int, params: Any) -> list[Any]:
    """The first ``n`` training instances of ``task`` (see the module docstring)."""
    from arm_env.tasks import TASK_NAMES, sample_task

    t = TASK_NAMES.index(task)
    return [sample_task(task, np.random.default_rng([POOL_SEED, t, i]), params)
            for i in range(n)]


@dataclasses.dataclass
class Plan:
    """An expert plan of one training instance (arrays of :class:`ILQRSolution`)."""

    task: Any
    controls: np.ndarray
    states: np.ndarray
    gains: np.ndarray
    cost: float
    wall_s: float

    def solution(self, params: Any) -> Any:
        """As an :class:`arm_env.baselines.ilqr.ILQRSolution` (what the labeller takes)."""
        from arm_env.baselines.ilqr import ILQRSolution

        return ILQRSolution(self.task, params, self.controls, self.states, self.gains,
                            self.cost, {}, [self.cost], 0, "cached", self.wall_s)


def solve_plan(job: tuple[Any, Any]) -> Plan:
    """The expert plan (``solve_expert``, wide search) of one ``(task, params)``: a job of
    :func:`expert_plans` (in this process or a Ray worker)."""
    from arm_env.baselines.expert import solve_expert

    limit_threads(1)
    task, params = job
    t0 = time.perf_counter()
    sol = solve_expert(task, params, cache=False)
    return Plan(task, sol.controls, sol.states, sol.gains, float(sol.cost),
                time.perf_counter() - t0)


SAVE_EVERY_S = 60.0
"""Least seconds between two rewrites of the plan cache by :func:`expert_plans`."""


def expert_plans(task: str, n: int, params: Any, cache: str | Path | None,
                 progress: bool = True, backend: str = "serial", workers: int = 2,
                 address: str | None = None) -> list[Plan]:
    """Expert plans (``solve_expert``, wide search) of the first ``n`` training instances,
    read from / added to ``cache/<task>.npz`` (plain arrays, ``allow_pickle=False``; a
    cached plan is used only if its stored task equals the instance). Missing plans are
    solved as independent jobs (:func:`solve_plan`; ``backend`` ``"serial"`` or ``"ray"``,
    :mod:`arm_env.train.parallel`), a chunk at a time, the cache written after a chunk at
    most every :data:`SAVE_EVERY_S` seconds and after the last (atomically: an interrupted
    run keeps the plans of its last write)."""
    import contextlib

    from tqdm.auto import tqdm

    from arm_env.tasks import Task
    from arm_env.train.parallel import map_jobs, ray_session

    tasks = training_tasks(task, n, params)
    known: dict[int, Plan] = {}
    path = Path(cache) / f"{task}-dt{params.dt:g}.npz" if cache else None
    if path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) == CACHE_FORMAT:
                stored = json.loads(str(z["tasks"]))
                # each z[key] reads the whole array anew: read each once (per plan, 1000
                # plans held 1000 copies of the gains, 21 GB)
                arr = {k: z[k] for k in ("controls", "states", "gains", "cost", "wall_s")}
                for i, d in enumerate(stored[:n]):
                    if Task.from_dict(d, params) == tasks[i]:
                        known[i] = Plan(tasks[i], arr["controls"][i], arr["states"][i],
                                        arr["gains"][i], float(arr["cost"][i]),
                                        float(arr["wall_s"][i]))
    missing = [i for i in range(n) if i not in known]
    chunk = 10 if backend == "serial" else max(10, 2 * workers)
    bar = tqdm(total=len(missing), desc=f"expert plans {task}", unit="plan",
               disable=not progress or not missing, dynamic_ncols=True)
    saved = time.perf_counter()
    # one Ray instance for every chunk (map_jobs reuses a running one; started per chunk it
    # cost ~14 s a chunk, more than the chunk's plans)
    session = ray_session(workers, address) if backend == "ray" and missing \
        else contextlib.nullcontext()
    with session:
        for start in range(0, len(missing), chunk):
            part = missing[start:start + chunk]
            for i, plan in zip(part, map_jobs(solve_plan, [(tasks[i], params) for i in part],
                                              backend, workers, address)):
                known[i] = plan
            bar.update(len(part))
            last = start + chunk >= len(missing)
            # the whole cache is rewritten: at most every SAVE_EVERY_S seconds (and at the
            # end), so that thousands of plans do not spend their time rewriting it
            if path is not None and (last or time.perf_counter() - saved >= SAVE_EVERY_S):
                saved = time.perf_counter()
                prefix = []
                for i in range(n):  # the cache holds the first plans without a gap
                    if i not in known:
                        break
                    prefix.append(known[i])
                _save_plans(path, prefix)
    bar.close()
    return [known[i] for i in range(n)]


def _save_plans(path: Path, plans: Sequence[Plan]) -> None:
    from arm_env.atomic import atomic_write

    arrays = {"format": np.array(CACHE_FORMAT),
              "tasks": np.array(json.dumps([p.task.to_dict() for p in plans])),
              "controls": np.stack([p.controls for p in plans]),
              "states": np.stack([p.states for p in plans]),
              "gains": np.stack([p.gains for p in plans]),
              "cost": np.array([p.cost for p in plans]),
              "wall_s": np.array([p.wall_s for p in plans])}
    path.parent.mkdir(parents=True, exist_ok=True)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)

    atomic_write(path, write)


def observation(x: np.ndarray, k: int, n_steps: int, goal: np.ndarray) -> np.ndarray:
    """The goal observation of the environment (``ArmHoldingRodEnv._observation``)."""
    return np.concatenate((x, (k / n_steps,), goal))


def first_observations(plans: Sequence[Plan], n_steps: int) -> np.ndarray:
    """The goal observation at ``k = 0`` of each plan's instance, ``(n, 17)``: what the
    mode gate sees."""
    return np.stack([observation(p.states[0], 0, n_steps, p.task.goal()) for p in plans])


def plan_data(plans: Sequence[Plan], params: Any
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """BC data: the observations along each plan, its controls and its feedback gains,
    ``(n N, 17)``, ``(n N, 3)``, ``(n N, 3, 9)``."""
    n = params.n_steps
    obs, act, gains = [], [], []
    for p in plans:
        goal = p.task.goal()
        obs += [observation(p.states[k], k, n, goal) for k in range(n)]
        act.append(p.controls)
        gains.append(p.gains)
    return np.asarray(obs), np.concatenate(act), np.concatenate(gains)


# ---------------------------------------------------------------------- learner
def fit(obs: np.ndarray, act: np.ndarray, cfg: ImitationConfig, seed: int, bound: float,
        meta: dict[str, Any], gains: np.ndarray | None = None, norm_rows: int | None = None
        ) -> Any:
    """Fit an MLP ``obs -> act`` (standardized MSE, Adam, cosine schedule, ``cfg.steps``
    steps) and return it as a :class:`arm_env.train.bc.BCPolicy` (actions clipped to
    ``+-bound``, the RL-ready id's bound).

    With ``gains`` (``(n, 3, 9)``: the expert's feedback gains ``K = du*/dx`` at each
    state, (4.8)) and ``cfg.gain_weight > 0``, a Sobolev term makes the network's Jacobian
    with respect to the state match ``K``: ``gain_weight * mean |(dpi/dx - K) v|^2`` in
    standardized units and per entry (each entry of ``K`` over its std on the data), on the
    first :data:`SOBOLEV_BATCH` samples of each minibatch (``torch.func.jacrev``).
    Without it the learner knows the expert's action on the data but not how the action
    must change off it, and its closed loop diverges from the very states it was trained on
    (docs/imitation.md).

    ``cfg.final_weight``: the weight of the samples of the last ``cfg.final_steps`` steps
    ``k >= N - final_steps`` (read from the observation's phase ``k / N``; default the last
    step alone) in the action term, the batch's weighted mean.
    The last action alone sets the final torques (the Euler step (3.4): ``tau^{N+1} = tau^N
    + u dt``), which a terminal state cost such as ``reach_state``'s weighs with
    ``w_final dt^2`` per unit of action error, where an earlier action's error is corrected
    by the actions after it (docs/imitation.md#the-last-action-2026-12-21).

    ``norm_rows``: standardize with the moments of the first ``norm_rows`` samples only (the
    expert plans' states, ahead of DAgger's aggregate), so that large labels far from the
    plans do not coarsen the scale of the states that matter.
    """
    import torch

    from arm_env.train.bc import BCPolicy, _moments, build_mlp
    from arm_env.train.features import feature_net

    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    obs = np.asarray(obs, dtype=np.float32)
    act = np.asarray(act, dtype=np.float32)
    o_mean, o_std = _moments(obs[:norm_rows])
    a_mean, a_std = _moments(act[:norm_rows])
    z_obs = torch.from_numpy((obs - o_mean) / o_std)
    z_act = torch.from_numpy((act - a_mean) / a_std)
    features = None
    n_steps = round(1.0 / float(meta["dt"]))  # the RL-ready horizon of 1 s
    if cfg.features != "none":
        from arm_env.params import ArmParams

        arm = ArmParams(dt=meta["dt"])
        lengths = list(arm.lengths)
        features = {"kinematic": {"kind": "kinematic", "lengths": lengths},
                    "time_to_go": {"kind": "time_to_go", "n_steps": n_steps},
                    "terminal": {"kind": "terminal", "lengths": lengths, "n_steps": n_steps,
                                 "dt": float(meta["dt"])},
                    "terminal_accel": {"kind": "terminal_accel", "n_steps": n_steps,
                                       "constants": [float(v) for v in arm.constants],
                                       "dt": float(meta["dt"])}}[cfg.features]
    net = feature_net(features, build_mlp, obs.shape[1], act.shape[1], cfg.hidden, o_mean,
                      o_std, obs[:norm_rows])
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.steps)
    n = len(obs)
    sobolev = gains is not None and cfg.gain_weight > 0
    head, inputs, feature_jac = fixed_inputs(net, z_obs, features is not None, sobolev)
    if sobolev:
        # K in standardized units: dz_u/dz_x = diag(1/a_std) K diag(o_std[:9])
        z_gain = np.asarray(gains, np.float32) * (o_std[:9][None, None, :] /
                                                  a_std[None, :, None])
        g_ref = z_gain[:norm_rows]
        g_scale = np.maximum(g_ref.std(0), 1e-6 * max(float(g_ref.std()), 1e-12))
        z_gain_t = torch.from_numpy((z_gain / g_scale).astype(np.float32))
        g_scale_t = torch.from_numpy(g_scale.astype(np.float32))
    weight = None
    if cfg.final_weight != 1.0:
        last = np.rint(obs[:, 9] * n_steps) >= n_steps - cfg.final_steps
        weight = torch.from_numpy(np.where(last, cfg.final_weight, 1.0).astype(np.float32))

    def action_loss(idx: Any) -> Any:
        if weight is None:  # the plain mean, as before the weight existed
            return torch.mean((head(inputs[idx]) - z_act[idx]) ** 2)
        err = torch.mean((head(inputs[idx]) - z_act[idx]) ** 2, dim=1)
        return torch.sum(weight[idx] * err) / torch.sum(weight[idx])

    def state_jacobian(sub: Any) -> Any:
        """``d net / d z_x`` on rows ``sub``: the head's Jacobian, through the fixed
        feature layer's (chain rule) when there is one."""
        jac = torch.func.vmap(torch.func.jacrev(head))(inputs[sub])
        if feature_jac is None:
            return jac[:, :, :9]
        width = z_obs.shape[1]
        return jac[:, :, :9] + jac[:, :, width:] @ feature_jac[sub]

    net.train()
    loss = torch.zeros(())
    for _ in range(cfg.steps):
        idx = torch.from_numpy(rng.integers(0, n, size=min(cfg.batch_size, n)))
        if sobolev:
            sub = idx[:SOBOLEV_BATCH]
            jac = state_jacobian(sub)
            loss = action_loss(idx) + cfg.gain_weight * \
                torch.mean((jac / g_scale_t - z_gain_t[sub]) ** 2)
        else:
            loss = action_loss(idx)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
    net.eval()
    env_kwargs = {"observation": "goal", "dt": float(meta["dt"]), "horizon": 1.0}
    meta = {**meta, "hidden": list(cfg.hidden), "transitions": int(n), "features": features,
            "final_weight": float(cfg.final_weight), "final_steps": int(cfg.final_steps),
            "final_train_loss": float(loss.item())}
    return BCPolicy(net, o_mean, o_std, a_mean, a_std, np.full(3, -bound),
                    np.full(3, bound), env_kwargs, meta)


FIXED_CHUNK = 4096
"""Rows per call when :func:`fixed_inputs` evaluates the feature layer over the data."""


def fixed_inputs(net: Any, z_obs: Any, has_features: bool, jacobian: bool
                 ) -> tuple[Any, Any, Any]:
    """What :func:`fit` trains on: ``(head, inputs, feature_jac)``.

    The feature layer in front of the MLP (:func:`arm_env.train.features.feature_net`) has no
    parameters (its moments are buffers), so its output for the training data, and (with
    ``jacobian``, for the Sobolev term) its Jacobian in the state's 9 standardized entries,
    are the same at every step: they are computed here once, in chunks of
    :data:`FIXED_CHUNK` rows, and the fit trains the MLP ``head`` on them. The network's
    state Jacobian is then ``dhead/dz_x + dhead/df @ df/dz_x`` (the chain rule). Without a
    feature layer: ``(net, z_obs, None)``."""
    import torch

    if not has_features:
        return net, z_obs, None
    layer, head = net[0], net[1]
    if any(True for _ in layer.parameters()):
        raise ValueError("the feature layer must have no trainable parameters")
    width = z_obs.shape[1]

    def features(z: Any) -> Any:
        return layer(z)[..., width:]

    outs, jacs = [], []
    with torch.no_grad():
        for start in range(0, len(z_obs), FIXED_CHUNK):
            z = z_obs[start:start + FIXED_CHUNK]
            outs.append(layer(z))
            if jacobian:
                jacs.append(torch.func.vmap(torch.func.jacrev(features))(z)[:, :, :9])
    inputs = torch.cat(outs)
    return head, inputs, torch.cat(jacs) if jacobian else None


# ---------------------------------------------------------------------- collection
def collect(plan: Plan, params: Any, labeller_kw: dict[str, Any], bound: float,
            act: Callable[[np.ndarray, int, np.ndarray], np.ndarray]
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """One labelled episode of instance ``plan.task`` from its start.

    At each step ``k`` the visited state is labelled by the expert
    (:class:`~arm_env.train.labeller.Labeller`); ``act(obs, k, label)`` returns the action
    executed (the learner's, the label, or the label plus noise), clipped to ``+-bound``. The
    episode stops at the horizon, at a refused state or when the arm diverges.

    Returns:
        the labelled observations, their labels, the labels' feedback gains, the number of
        expert re-solves and of refused states.
    """
    from arm_env.kernels import DIVERGENCE_LIMIT, step_one, within_limit
    from arm_env.train.labeller import Labeller

    lab = Labeller(plan.task, params, plan.solution(params), bound=bound, **labeller_kw)
    goal = plan.task.goal()
    n = params.n_steps
    x = np.asarray(plan.task.x_start, dtype=np.float64)
    nxt = np.empty(9)
    obs, labels, gains = [], [], []
    for k in range(n):
        label = lab.label(x, k)
        if not label.ok:
            break
        o = observation(x, k, n, goal)
        obs.append(o)
        labels.append(label.action)
        gains.append(label.gain)
        u = np.clip(np.asarray(act(o, k, label.action), dtype=np.float64), -bound, bound)
        step_one(x, u, params.constants, params.dt, nxt)
        if not within_limit(nxt, DIVERGENCE_LIMIT):
            break
        x = nxt.copy()
    return (np.asarray(obs).reshape(-1, 17), np.asarray(labels).reshape(-1, 3),
            np.asarray(gains).reshape(-1, 3, 9), lab.solves, lab.refused)


@dataclasses.dataclass(frozen=True)
class LabelJob:
    """One labelled episode of a DAgger round or DART iteration, as an independent job.

    ``mode`` ``"dagger"`` (or ``"mdagger"``): at each step execute the expert's label with
    probability ``beta``, else ``policy``'s action (a mode-gated policy keeps the mode its gate
    picked at step 0); ``"dart"``: the label plus Gaussian noise ``chol @ z``. The
    random draws come from ``default_rng(rng_seed)``, the episode's own stream, so the
    episode does not depend on which worker runs it or in what order."""

    plan: Plan
    params: Any
    labeller_kw: dict[str, Any]
    bound: float
    mode: str
    rng_seed: tuple[int, ...]
    policy: Any = None
    beta: float = 0.0
    chol: np.ndarray | None = None


def label_episode(job: LabelJob) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """:func:`collect` of one :class:`LabelJob` (run in this process or a Ray worker)."""
    limit_threads(1)
    rng = np.random.default_rng(list(job.rng_seed))
    if job.mode in ("dagger", "mdagger"):
        held: list[Any] = [None]  # a mode-gated learner's mode, picked at step 0

        def act(o: np.ndarray, k: int, label: np.ndarray) -> np.ndarray:
            a, held[0] = job.policy.predict(o, state=held[0], episode_start=np.array([k == 0]))
            return label if rng.random() < job.beta else a
    elif job.mode == "dart":
        def act(o: np.ndarray, k: int, label: np.ndarray) -> np.ndarray:
            return label + job.chol @ rng.standard_normal(3)
    else:
        raise ValueError(f"unknown labelling mode {job.mode!r}")
    return collect(job.plan, job.params, job.labeller_kw, job.bound, act)


# ---------------------------------------------------------------------- evaluation
def suite_instances(cfg: ImitationConfig) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The suite and its episodes of ``cfg.task`` (at most ``cfg.eval_episodes``)."""
    from arm_env.train.suite import load_suite

    suite = load_suite(cfg.suite)
    eps = [ep for ep in suite["episodes"] if ep["task"]["name"] == cfg.task]
    if not eps:
        raise ValueError(f"suite {cfg.suite} has no instance of {cfg.task}")
    return suite, eps[:cfg.eval_episodes] if cfg.eval_episodes else eps


def evaluate_policy(policy: Any, suite: dict[str, Any], episodes: Sequence[dict[str, Any]],
                    refs: dict[str, Any]) -> dict[str, Any]:
    """Nominal-track episodes of ``policy`` on ``episodes`` through the leaderboard's
    :func:`~arm_env.train.evaluation.run_episode`: per episode ``J / J*``, success and the
    cost ``J`` itself, and their :func:`arm_env.train.metrics.aggregate` (geometric median,
    IQM, success; 95 % bootstrap intervals)."""
    from arm_env.tasks import Task
    from arm_env.train import metrics
    from arm_env.train.evaluation import run_episode, score_episode
    from arm_env.train.suite import suite_params

    entry = learner_entry(policy)
    params = suite_params(suite)
    ratios, succ, costs = [], [], []
    for ep in episodes:
        res = run_episode(entry, Task.from_dict(ep["task"], params), ep["seed"], "nominal",
                          suite["env"])
        ratios.append(score_episode(res["return"], refs[ep["id"]])["cost_ratio"])
        succ.append(bool(res["success"]))
        costs.append(-float(res["return"]))
    agg = metrics.aggregate(np.asarray(ratios)[None], np.asarray(succ)[None], rng=0)
    # the costs J themselves too: a record can be rescored when an instance's J* improves
    return {"ratios": ratios, "successes": succ, "costs": costs, **{k: agg[k] for k in (
        "median_ratio", "median_ratio_ci", "iqm_ratio", "iqm_ratio_ci", "success_ci",
        "n_diverged")}, "success_rate": agg["success"]}


def forced_mode_costs(policy: Any, tasks: Sequence[Any], env_cfg: dict[str, Any],
                      progress: bool = False, batch: int = 256) -> np.ndarray:
    """``J`` of a mode-gated ``policy`` on each task with each of its modes forced, nominal
    track, ``(len(tasks), n_modes)``: the leaderboard's episode
    (:func:`~arm_env.train.evaluation.run_episode`, reset seed 0), ``batch`` episodes in
    lockstep with one batched ``predict`` a step (:func:`arm_env.train.batch_rollout.
    batch_returns`; ``batch=1``: the leaderboard's returns to the last bit, larger batches to
    the round-off of the network's batched products; benchmarks/relabel_batch.py). A
    progress bar over the batches with ``progress``."""
    from arm_env.train.batch_rollout import batch_returns

    if policy.gate is None:
        raise ValueError("forced_mode_costs needs a mode-gated policy (its gate is None)")
    m = policy.gate.n_modes
    every = [task for task in tasks for _ in range(m)]
    modes = np.tile(np.arange(m), len(tasks))
    return -batch_returns(policy, every, env_cfg, modes, batch, progress).reshape(len(tasks), m)


def late_labels(policy: Any, plans: Sequence[Plan], params: Any, env_cfg: dict[str, Any],
                bound: float, start: int, progress: bool = False
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
    """DAgger's labels where the learner loses the optimum: the end of the horizon
    (docs/imitation.md#the-end-of-the-horizon-2026-12-21).

    The mode-gated ``policy`` drives one nominal episode on each plan's instance (its own
    gate; :func:`learner_episode`, the leaderboard's episode), and each of its states from
    step ``start`` on is labelled with the first control (clipped to ``+-bound``) and gain of
    the optimal plan of the remaining horizon from there
    (:func:`~arm_env.train.labeller.best_rest_plan` from the learner's own remaining actions
    and from the previous label's plan, shifted; the first from the expert's plan). The
    labelled observations carry the one-hot of the mode that drove them (the gate's on the
    first observation), so the labels correct the policy that made the error. Returns the
    observations (with the one-hot), labels, gains and ``{"late_labels", "late_unlabelled",
    "late_label_s"}``.
    """
    from tqdm.auto import tqdm

    from arm_env.train.labeller import best_rest_plan

    t0 = time.perf_counter()
    n = params.n_steps
    if not 0 <= start < n:
        raise ValueError(f"start must be a step in [0, {n}), got {start}")
    rows, row_modes, labels, gains = [], [], [], []
    missing = 0
    for plan in tqdm(plans, desc="late labels", unit="episode", disable=not progress,
                     dynamic_ncols=True):
        run = learner_episode(policy, plan.task, env_cfg)
        observations = np.asarray(run.observations, dtype=np.float64)
        actions = np.asarray(run.actions, dtype=np.float64)
        mode = int(policy.gate.modes(observations[:1])[0])
        prev, prev_k = plan.controls, 0
        for k in range(start, len(actions)):  # an episode that diverged stops early
            sol = best_rest_plan(plan.task, params, observations[k, :9], k,
                                 [actions[k:], prev[k - prev_k:]])
            if sol is None or not np.all(np.isfinite(sol.controls[0])):
                missing += 1
                continue
            prev, prev_k = sol.controls, k
            rows.append(observations[k])
            row_modes.append(mode)
            labels.append(np.clip(sol.controls[0], -bound, bound))
            gains.append(sol.gains[0])
    obs_rows = np.asarray(rows).reshape(-1, 17)
    onehot = policy.gate.one_hot(np.asarray(row_modes, dtype=np.int64)) if rows else \
        np.zeros((0, policy.gate.n_modes))
    return (np.concatenate([obs_rows, onehot], axis=1), np.asarray(labels).reshape(-1, 3),
            np.asarray(gains).reshape(-1, 3, 9),
            {"late_labels": len(rows), "late_unlabelled": missing,
             "late_label_s": time.perf_counter() - t0})


def relabel_gate(policy: Any, plans: Sequence[Plan], params: Any, env_cfg: dict[str, Any],
                 seed: int, hidden: Sequence[int], progress: bool = False
                 ) -> tuple[Any, dict[str, Any]]:
    """A gate fitted to the policy's own best mode (docs/imitation.md#the-gate-relabelled):
    each plan's instance is run with every mode forced (:func:`forced_mode_costs`), labelled
    with the mode of the lowest ``J``, and a :class:`~arm_env.train.modes.ModeGate` is
    fitted from the instances' first observations to those labels. Returns the gate and
    ``gate_agree`` (instances where the policy's gate picked that mode), ``gate_rollouts``
    and ``gate_relabel_s``."""
    from arm_env.train.modes import ModeGate

    t0 = time.perf_counter()
    costs = forced_mode_costs(policy, [p.task for p in plans], env_cfg, progress)
    best = costs.argmin(1)
    first = first_observations(plans, params.n_steps)
    agree = int((policy.gate.modes(first) == best).sum())
    gate = ModeGate.fit(first, best, policy.gate.n_modes, seed, hidden)
    return gate, {"gate_agree": agree, "gate_rollouts": int(costs.size),
                  "gate_relabel_s": time.perf_counter() - t0}


def run_modes(policy: Any, task: str, pool: int, demos: int, seed: int, modes: int,
              params: Any, cache: str | Path) -> tuple[list[Plan], np.ndarray, np.ndarray]:
    """The training plans of an ``mbcs`` run (``demos`` of ``pool``, seed ``seed``'s subset,
    as :meth:`_Run._subset`) with their k-means modes and the mode centres, recomputed as the
    run computed them; ``ValueError`` when the number of modes is not the model's gate's
    (other ``pool``/``demos``/``seed``/``modes`` than the run's)."""
    from arm_env.train.modes import mode_centres, mode_labels

    plans = expert_plans(task, pool, params, cache, progress=False)
    train = [plans[(seed * demos + i) % pool] for i in range(demos)]
    states = np.stack([p.states for p in train])
    labels, m = mode_labels(states, min(modes, demos), seed)
    if m != policy.gate.n_modes:
        raise ValueError(f"the recomputed labels have {m} modes, the model's gate "
                         f"{policy.gate.n_modes}: --pool/--demos/--seed/--modes are not the "
                         "run's")
    return train, labels, mode_centres(states, labels, m)


def references_for(suite: dict[str, Any], episodes: Sequence[dict[str, Any]]
                   ) -> dict[str, Any]:
    """``J*`` and the zero policy's return of each episode (stored in suites v2 and v3)."""
    from arm_env.train.evaluation import references

    return references({**suite, "episodes": list(episodes)})


def task_suite(task: str) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any], Any]:
    """The current suite's evaluation set of ``task`` as the runs score it: the suite, its
    episodes of the task, their references (:func:`references_for`) and the suite's
    :class:`~arm_env.params.ArmParams` (what the probes in ``scripts/evidence`` start from)."""
    from arm_env.train.suite import suite_params

    suite, episodes = suite_instances(ImitationConfig(task=task))
    return suite, episodes, references_for(suite, episodes), suite_params(suite)


def model_task(policy: Any, task: str | None, path: str) -> str:
    """The task a probe of a saved model runs: ``task``, or the one the model was trained
    on (its meta) when ``task`` is None; ``ValueError`` naming ``path`` when neither names
    one or they differ."""
    from arm_env.tasks import TASK_NAMES

    trained = policy.meta.get("task")
    if task is None:
        if trained not in TASK_NAMES:
            raise ValueError(f"{path} names no task it was trained on: give --task")
        return str(trained)
    if trained in TASK_NAMES and trained != task:
        raise ValueError(f"{path} was trained on {trained!r}, not {task!r}")
    return task


def probe_setup(path: str, task: str | None) -> tuple[Any, str, dict[str, Any],
                                                     list[dict[str, Any]], Any]:
    """What a probe of the saved model at ``path`` runs on: the model
    (:class:`~arm_env.train.bc.BCPolicy`), its task (:func:`model_task`), the current suite,
    its episodes of the task and its :class:`~arm_env.params.ArmParams`."""
    from arm_env.train.bc import BCPolicy

    policy = BCPolicy.load(path)
    task = model_task(policy, task, path)
    suite, episodes, _, params = task_suite(task)
    return policy, task, suite, episodes, params


FIT_FIELDS = ("task", "pool", "hidden", "steps", "batch_size", "lr", "gain_weight",
              "final_weight", "final_steps", "modes", "features", "suite")
"""The settings a mode-gated learner's fit depends on besides its seed (the file name) and
its number of plans (:meth:`_Run._fit_settings`)."""


def _jsonable_settings(settings: dict[str, Any]) -> dict[str, Any]:
    """Tuples as lists: the settings as they read back from a model file's JSON."""
    return json.loads(json.dumps(settings))


def load_fit(path: Path, settings: dict[str, Any]) -> Any:
    """The fit a stopped run kept at ``path`` before its gate's relabelling
    (:meth:`_Run._mbcs`), if it exists and was made with ``settings``; else ``None``
    (a file of other settings is left alone: this run fits again and overwrites it)."""
    from arm_env.train.bc import BCPolicy

    if not path.is_file():
        return None
    try:
        policy = BCPolicy.load(path)
    except ValueError as exc:
        print(f"  {path}: not reused ({exc})", flush=True)
        return None
    if policy.meta.get("fit_settings") != settings or policy.gate is None \
            or "fit_wall_s" not in policy.meta:
        print(f"  {path}: not reused (made with other settings)", flush=True)
        return None
    return policy


def learner_entry(policy: Any) -> Any:
    """``policy`` (a learned model, or any callable of the goal observation) as a
    leaderboard row: what :func:`~arm_env.train.evaluation.run_episode` runs."""
    from arm_env.train.policies import PolicyEntry

    return PolicyEntry("learner", lambda env: policy, "goal", None)


def learner_episode(policy: Any, task: Any, env_cfg: dict[str, Any], seed: int = 0) -> Any:
    """One recorded nominal episode of ``policy`` on ``task`` as the leaderboard runs it
    (:func:`~arm_env.train.evaluation.run_episode`): the
    :class:`~arm_env.rollout.Episode`, which the probes in ``scripts/evidence`` and
    :func:`late_labels` replay."""
    from arm_env.train.evaluation import run_episode

    return run_episode(learner_entry(policy), task, seed, "nominal", env_cfg)["episode"]


def load_gated(path: str | Path) -> Any:
    """A mode-gated :class:`~arm_env.train.bc.BCPolicy` model file; ``ValueError`` naming
    the file when it has no gate."""
    from arm_env.train.bc import BCPolicy

    policy = BCPolicy.load(path)
    if policy.gate is None:
        raise ValueError(f"{path} is not a mode-gated model (no gate)")
    return policy


# ---------------------------------------------------------------------- the run
class _Run:
    """State of one run: plans, evaluation set, records and counters."""

    def __init__(self, cfg: ImitationConfig) -> None:
        from arm_env.params import ArmParams
        from arm_env.registration import RL_ACTION_BOUNDS

        self.cfg = cfg
        self.suite, self.episodes = suite_instances(cfg)
        self.params = ArmParams(dt=self.suite["env"]["dt"], horizon=self.suite["env"]["horizon"])
        self.bound = float(RL_ACTION_BOUNDS[cfg.task])
        self.refs = references_for(self.suite, self.episodes)
        self.labeller_kw = {"max_iter": cfg.max_iter, "refuse_factor": cfg.refuse_factor}
        self.out = Path(cfg.out)
        self.t0 = time.perf_counter()
        self.records: list[dict[str, Any]] = []
        self._fits: dict[tuple[int, int, bool], tuple[Any, tuple[np.ndarray, ...]]] = {}
        self._mfits: dict[tuple[int, int], tuple[Any, tuple[np.ndarray, ...], np.ndarray]] = {}
        t0 = time.perf_counter()
        self.plans = expert_plans(cfg.task, cfg.pool, self.params, cfg.cache, cfg.progress,
                                  cfg.backend, cfg.workers, cfg.address)
        self.plan_wall = time.perf_counter() - t0
        self.plan_solve_s = float(sum(p.wall_s for p in self.plans))

    def meta(self, method: str, seed: int, **extra: Any) -> dict[str, Any]:
        return {"trainer": "arm_env.train.dagger", "method": method, "task": self.cfg.task,
                "seed": seed, "dt": self.params.dt, **extra}

    def _model_path(self, name: str, seed: int, suffix: str = ".pt") -> Path:
        """``<out>/<task>/<name>-s<seed><suffix>``, the tag after the method's name."""
        if self.cfg.tag:
            name = name.replace("-", f"-{self.cfg.tag}-", 1)
        return self.out / self.cfg.task / f"{name}-s{seed}{suffix}"

    def _fit_settings(self, n: int) -> dict[str, Any]:
        """What a mode-gated fit on ``n`` plans depends on (:data:`FIT_FIELDS`, the plans'
        step ``dt`` and ``n``): a kept fit is reused only when all of them agree."""
        cfg = self.cfg
        return _jsonable_settings({"dt": self.params.dt, "demos": n,
                                   **{f: getattr(cfg, f) for f in FIT_FIELDS}})

    def record(self, method: str, seed: int, policy: Any, name: str, **fields: Any) -> None:
        t0 = time.perf_counter()
        if self.cfg.tag:
            method = f"{method}-{self.cfg.tag}"
        ev = evaluate_policy(policy, self.suite, self.episodes, self.refs)
        path = self._model_path(name, seed)
        policy.save(path)
        rec = {"task": self.cfg.task, "method": method, "seed": seed, "model": repo_path(path),
               **fields, "eval_wall_s": time.perf_counter() - t0, **ev}
        self.records.append(rec)
        print(f"  {self.cfg.task} {name} seed {seed}: median J/J* {rec['median_ratio']:.4g}, "
              f"success {100 * rec['success_rate']:.0f} %, labels "
              f"{fields.get('expert_labels', 0)}, plans {fields.get('expert_plans')}, "
              f"{time.perf_counter() - self.t0:.0f} s", flush=True)

    # ------------------------------------------------------------------ methods
    def _subset(self, seed: int, n: int) -> list[int]:
        """Plans of BC-``n`` for ``seed``: ``s n .. s n + n - 1`` mod ``pool``."""
        return [(seed * n + i) % self.cfg.pool for i in range(n)]

    def _bc(self, seed: int, n: int, sobolev: bool) -> tuple[Any, tuple[np.ndarray, ...]]:
        key = (seed, n, sobolev)
        if key not in self._fits:
            t0 = time.perf_counter()
            idx = self._subset(seed, n)
            obs, act, gains = plan_data([self.plans[i] for i in idx], self.params)
            method = "bcs" if sobolev else "bc"
            cfg = self.cfg if sobolev else dataclasses.replace(self.cfg, gain_weight=0.0)
            pol = fit(obs, act, cfg, seed, self.bound,
                      self.meta(method, seed, demos=n, gain_weight=cfg.gain_weight),
                      gains=gains)
            self.record(method, seed, pol, f"{method}-{n}", demos=n, expert_plans=n,
                        expert_labels=0, transitions=len(obs),
                        train_wall_s=time.perf_counter() - t0,
                        plan_solve_s=float(sum(self.plans[i].wall_s for i in idx)))
            self._fits[key] = (pol, (obs, act, gains))
        return self._fits[key]

    def bc(self, seed: int) -> None:
        for n in self.cfg.demos:
            self._bc(seed, n, sobolev=False)

    def bcs(self, seed: int) -> None:
        for n in self.cfg.sobolev_demos or self.cfg.demos:
            self._bc(seed, n, sobolev=True)

    def _mbcs(self, seed: int, n: int) -> tuple[Any, tuple[np.ndarray, ...], np.ndarray]:
        """The mode-gated learner on plans ``_subset(seed, n)`` (cached): the policy (gate
        attached), its training data (observations with the one-hot mode, controls, gains)
        and the mode centres (:func:`~arm_env.train.modes.mode_centres`)."""
        from arm_env.train.modes import ModeGate, mode_centres, mode_labels

        key = (seed, n)
        if key in self._mfits:
            return self._mfits[key]
        cfg = self.cfg
        t0 = time.perf_counter()
        plans = [self.plans[i] for i in self._subset(seed, n)]
        states = np.stack([p.states for p in plans])
        labels, m = mode_labels(states, min(cfg.modes, n), seed)
        centres = mode_centres(states, labels, m)
        obs, act, gains = plan_data(plans, self.params)
        steps = self.params.n_steps
        gate = ModeGate.fit(obs[::steps], labels, m, seed, cfg.hidden)
        x = np.concatenate([obs, gate.one_hot(np.repeat(labels, steps))], axis=1)
        relabel: dict[str, Any] = {}
        keep = cfg.gate_relabel and m > 1  # the relabelling is long: keep the fit before it
        fit_path = self._model_path(f"mbcs-{n}", seed, ".fit.pt")
        settings = self._fit_settings(n)
        policy = load_fit(fit_path, settings) if keep else None
        if policy is None:
            policy = fit(x, act, cfg, seed, self.bound,
                         self.meta("mbcs", seed, demos=n, gain_weight=cfg.gain_weight,
                                   modes=m), gains=gains)
            policy.gate = gate
            if keep:
                policy.meta.update(fit_settings=settings, fit_wall_s=time.perf_counter() - t0)
                policy.save(fit_path)
        else:
            relabel["fit_reused"] = repo_path(fit_path)
            print(f"  {cfg.task} mbcs-{n} seed {seed}: the fit of {fit_path} reused "
                  f"(its settings are this run's)", flush=True)
        if keep:
            policy.gate, more = relabel_gate(policy, plans, self.params, self.suite["env"],
                                             seed, cfg.hidden, cfg.progress)
            relabel.update(more, fit_wall_s=float(policy.meta["fit_wall_s"]))
        self.record("mbcs", seed, policy, f"mbcs-{n}", demos=n, expert_plans=n,
                    expert_labels=0, transitions=len(obs), modes=m,
                    mode_sizes=np.bincount(labels, minlength=m).tolist(),
                    train_wall_s=time.perf_counter() - t0,
                    plan_solve_s=float(sum(p.wall_s for p in plans)), **relabel)
        if keep:
            fit_path.unlink(missing_ok=True)  # the recorded model holds the same fit
        self._mfits[key] = (policy, (x, act, gains), centres)
        if cfg.late_labels:
            self._late(seed, n, plans, policy, (x, act, gains), m)
        return self._mfits[key]

    def _late(self, seed: int, n: int, plans: Sequence[Plan], policy: Any,
              data: tuple[np.ndarray, ...], m: int) -> None:
        """``mbcs-late``: the mode-gated learner refitted on its plans and on the expert's
        labels of its own late states on ``late_labels`` of them (:func:`late_labels`)."""
        cfg = self.cfg
        t0 = time.perf_counter()
        start = min(round(cfg.late_from * self.params.n_steps), self.params.n_steps - 1)
        lobs, lact, lgain, late = late_labels(policy, plans[:cfg.late_labels], self.params,
                                              self.suite["env"], self.bound, start,
                                              cfg.progress)
        x, act, gains = (np.concatenate([a, b]) for a, b in zip(data, (lobs, lact, lgain)))
        late_policy = fit(x, act, cfg, seed, self.bound,
                          self.meta("mbcs-late", seed, demos=n, gain_weight=cfg.gain_weight,
                                    modes=m, late_from=cfg.late_from), gains=gains,
                          norm_rows=len(data[0]))
        late_policy.gate = policy.gate
        relabel: dict[str, Any] = {}
        if cfg.gate_relabel and m > 1:
            late_policy.gate, relabel = relabel_gate(late_policy, plans, self.params,
                                                     self.suite["env"], seed, cfg.hidden,
                                                     cfg.progress)
        self.record("mbcs-late", seed, late_policy, f"mbcs-late-{n}", demos=n,
                    expert_plans=n, expert_labels=late["late_labels"], transitions=len(x),
                    modes=m, late_from=cfg.late_from, late_episodes=len(plans[:cfg.late_labels]),
                    late_unlabelled=late["late_unlabelled"], late_label_s=late["late_label_s"],
                    train_wall_s=time.perf_counter() - t0, **relabel)

    def mbcs(self, seed: int) -> None:
        """BC + Sobolev given the plan's mode, with the gate that picks it
        (:mod:`arm_env.train.modes`), for every N of the BC + Sobolev curve."""
        for n in self.cfg.sobolev_demos or self.cfg.demos:
            self._mbcs(seed, n)

    def _episode_plan(self, seed: int, rnd: int, e: int) -> int:
        """The training instance of episode ``e`` of round ``rnd`` (cycling over the pool,
        starting after the initial demonstrations)."""
        cfg = self.cfg
        return (seed * cfg.init_demos + cfg.init_demos + (rnd - 1) * cfg.episodes + e) \
            % cfg.pool

    def _labelled(self, seed: int, rnd: int, method: str, **mode: Any
                  ) -> tuple[tuple[np.ndarray, ...], int, int, list[int], list[int]]:
        """The round's labelled episodes, run as independent jobs (``cfg.backend``): the
        concatenated (observations, labels, gains), the numbers of re-solves and refused
        states, and per episode its pool index and number of labelled states."""
        from arm_env.train.parallel import map_jobs

        cfg = self.cfg
        idx = [self._episode_plan(seed, rnd, e) for e in range(cfg.episodes)]
        jobs = [LabelJob(self.plans[i], self.params, self.labeller_kw, self.bound, method,
                         (seed, METHODS.index(method), rnd, e), **mode)
                for e, i in enumerate(idx)]
        t0 = time.perf_counter()
        results = map_jobs(label_episode, jobs, cfg.backend, cfg.workers, cfg.address)
        if cfg.progress:
            print(f"  {cfg.task} {method} r{rnd} s{seed}: {len(jobs)} labelled episodes "
                  f"({cfg.backend}) in {time.perf_counter() - t0:.1f} s", flush=True)
        data = tuple(np.concatenate([r[j] for r in results]) for j in range(3))
        return (data, sum(r[3] for r in results), sum(r[4] for r in results), idx,
                [len(r[0]) for r in results])

    def _iterate(self, seed: int, method: str) -> None:
        """DAgger (``method="dagger"``) or DART from BC(-Sobolev) on ``init_demos`` plans, or
        mode-gated DAgger (``"mdagger"``) from the mode-gated learner on them: its visited
        states get the mode of their instance's expert plan (the nearest mode centre: the
        labels follow that plan's local optimum), and each round refits the gate on the first
        observations of every instance used as well as the policy on the aggregate."""
        from arm_env.train.modes import ModeGate, nearest_mode

        cfg = self.cfg
        t0 = time.perf_counter()
        gated = method == "mdagger"
        if gated:
            policy, data, centres = self._mbcs(seed, cfg.init_demos)
            m, steps = len(centres), self.params.n_steps
            gate_obs = [data[0][::steps, :-m]]  # the plans' first observations
            gate_modes = [np.argmax(data[0][::steps, -m:], axis=1)]
        else:
            policy, data = self._bc(seed, cfg.init_demos, sobolev=cfg.gain_weight > 0)
        n_expert = len(data[0])
        used = set(self._subset(seed, cfg.init_demos))
        labels = refused = 0
        if method == "dart":
            # the noise: the learner's error covariance on held-out expert states (the next
            # plans of the pool), then on the latest noisy-expert data
            held = plan_data([self.plans[self._episode_plan(seed, 1, e)]
                              for e in range(min(10, cfg.pool))], self.params)[:2]
        n_rounds = cfg.dart_rounds if method == "dart" else cfg.rounds
        for rnd in range(1, n_rounds + 1):
            if method == "dart":
                err = policy.predict(held[0].astype(np.float32))[0] - held[1]
                cov = cfg.dart_scale * np.cov(err.T) + 1e-9 * np.eye(3)
                mode: dict[str, Any] = {"chol": np.linalg.cholesky(cov)}
                extra: dict[str, Any] = {"noise_std": np.sqrt(np.diag(cov)).tolist()}
            else:
                beta = cfg.beta_decay ** rnd
                mode = {"policy": policy, "beta": beta}
                extra = {"beta": beta, **({"modes": m} if gated else {})}
            new, s, r, ep_idx, counts = self._labelled(seed, rnd, method, **mode)
            if method == "dart":
                held = new[:2]
            fresh = [i for i in dict.fromkeys(ep_idx) if i not in used]
            if gated:
                plan_mode = {i: nearest_mode(centres, self.plans[i].states)[0]
                             for i in set(ep_idx)}
                onehot = policy.gate.one_hot(np.repeat([plan_mode[i] for i in ep_idx],
                                                       counts))
                new = (np.concatenate([new[0], onehot], axis=1), *new[1:])
                if fresh:
                    gate_obs.append(first_observations([self.plans[i] for i in fresh],
                                                       steps))
                    gate_modes.append(np.array([plan_mode[i] for i in fresh], dtype=np.int64))
            data = tuple(np.concatenate([a, b]) for a, b in zip(data, new))
            used |= set(fresh)
            labels += s
            refused += r
            fit_cfg = cfg if not cfg.grow_steps else dataclasses.replace(
                cfg, steps=min(10**7, round(cfg.steps * len(data[0]) / n_expert)))
            policy = fit(data[0], data[1], fit_cfg, seed, self.bound,
                         self.meta(method, seed, round=rnd, gain_weight=cfg.gain_weight,
                                   **extra), gains=data[2],
                         norm_rows=n_expert if cfg.expert_norm else None)
            if gated:
                policy.gate = ModeGate.fit(np.concatenate(gate_obs),
                                           np.concatenate(gate_modes), m, seed, cfg.hidden)
            self.record(method, seed, policy, f"{method}-r{rnd}", round=rnd, **extra,
                        expert_plans=len(used), expert_labels=labels, refused=refused,
                        transitions=len(data[0]), train_wall_s=time.perf_counter() - t0)

    def dagger(self, seed: int) -> None:
        self._iterate(seed, "dagger")

    def mdagger(self, seed: int) -> None:
        self._iterate(seed, "mdagger")

    def dart(self, seed: int) -> None:
        self._iterate(seed, "dart")


def record_path(cfg: ImitationConfig) -> Path:
    """``out/<task>.json`` (``out/<task>-<tag>.json`` for a variant)."""
    return Path(cfg.out) / (f"{cfg.task}-{cfg.tag}.json" if cfg.tag else f"{cfg.task}.json")


def run(cfg: ImitationConfig) -> dict[str, Any]:
    """Run ``cfg.methods`` for every seed on ``cfg.task``; write ``out/<task>.json``, merged
    into the record of an earlier run there (:func:`merge_record`)."""
    import contextlib

    from arm_env.train.parallel import ray_session

    cfg.validate()
    earlier_record(record_path(cfg), cfg.task, repo_path(cfg.suite))  # fail before training
    limit_threads(1)
    t0 = time.perf_counter()
    session = ray_session(cfg.workers, cfg.address) if cfg.backend == "ray" \
        else contextlib.nullcontext()
    with session:  # one Ray instance for the plans and every round's labelling jobs
        state = _Run(cfg)
        for seed in cfg.seeds:
            for method in cfg.methods:
                getattr(state, method)(seed)
    summary = {"task": cfg.task, "config": _jsonable(dataclasses.asdict(cfg)),
               "suite": repo_path(cfg.suite), "eval_episodes": len(state.episodes),
               "expert_plan_solve_s": state.plan_solve_s, "plan_wall_s": state.plan_wall,
               "wall_s": time.perf_counter() - t0, "records": state.records}
    summary = merge_record(record_path(cfg), summary)
    write_json(record_path(cfg), summary)
    return summary


def earlier_record(path: Path, task: str, suite: str) -> dict[str, Any] | None:
    """The run record already at ``path`` (None if there is none), checked to be one of
    ``task`` on ``suite``, so that a rerun can merge into it (:func:`merge_record`).

    Raises:
        ValueError: ``path`` is not a run record of ``task`` on ``suite`` (the message names
            the file and what differs; :func:`run` checks before training, so nothing is lost).
    """
    if not path.is_file():
        return None
    hint = "move it away or choose another --out or --tag"
    try:
        old = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: not a readable run record ({exc}); {hint}") from None
    if not isinstance(old, dict) or not isinstance(old.get("records"), list) \
            or not all(isinstance(r, dict) and isinstance(r.get("model"), str)
                       for r in old["records"]):
        raise ValueError(f"{path}: not a run record (no list 'records' of models); {hint}")
    for key, value in (("task", task), ("suite", suite)):
        if old.get(key) != value:
            raise ValueError(f"{path}: its {key} is {old.get(key)!r}, this run's {value!r}; "
                             f"a rerun merges only into a record of the same {key}: {hint}")
    return old


def merge_record(path: Path, summary: dict[str, Any]) -> dict[str, Any]:
    """``summary`` merged into the run record already at ``path`` (a rerun with the same
    ``--out``, task and tag): the earlier record's header stays, its models that this run
    did not retrain stay, this run's models replace those of the same model file (method,
    round or N, seed), and this run's settings are appended to ``later_runs``. No earlier
    record: ``summary`` itself. Raises ``ValueError`` as :func:`earlier_record`."""
    old = earlier_record(path, summary["task"], summary["suite"])
    if old is None:
        return summary
    fresh = {r["model"] for r in summary["records"]}
    records = [r for r in old["records"] if r["model"] not in fresh] + summary["records"]
    later = list(old.get("later_runs", [])) + [{
        "config": summary["config"], "wall_s": summary["wall_s"],
        "expert_plan_solve_s": summary["expert_plan_solve_s"],
        "models": sorted({r["model"] for r in summary["records"]})}]
    return {**old, "records": records, "later_runs": later}


def _jsonable(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=lambda o: list(o) if isinstance(o, tuple)
                                 else str(o)))


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The options of ``arm-rod dagger`` (flags that ``--quick`` sets default to ``None``)."""
    d = ImitationConfig()
    parser.add_argument("--task", default=d.task, help="task name (default %(default)s)")
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=None,
                        help=f"learners to run (default {' '.join(METHODS)})")
    parser.add_argument("--demos", type=int_arg(1), nargs="+", default=None, metavar="N",
                        help=f"BC curve: demonstrations per task (default {d.demos})")
    parser.add_argument("--sobolev-demos", type=int_arg(1), nargs="+", default=None,
                        metavar="N", help="BC + Sobolev curve's demonstrations (default: "
                                          "--demos)")
    parser.add_argument("--pool", type=int_arg(1), default=None,
                        help=f"training instances with expert plans (default {d.pool})")
    parser.add_argument("--seeds", type=int_arg(0), nargs="+", default=None,
                        help=f"training seeds (default {d.seeds})")
    parser.add_argument("--init-demos", type=int_arg(1), default=None,
                        help=f"demonstrations of DAgger's round 0 (default {d.init_demos})")
    parser.add_argument("--rounds", type=int_arg(0), default=None,
                        help=f"DAgger rounds / DART iterations (default {d.rounds})")
    parser.add_argument("--dart-rounds", type=int_arg(0), default=None,
                        help=f"DART iterations (default {d.dart_rounds})")
    parser.add_argument("--episodes", type=int_arg(1), default=None,
                        help=f"labelled episodes per round (default {d.episodes})")
    parser.add_argument("--beta-decay", type=float_arg(0.0, 1.0), default=None,
                        help=f"DAgger beta_r = decay**r (default {d.beta_decay})")
    parser.add_argument("--dart-scale", type=float_arg(0.0, 1e6), default=None,
                        help=f"DART noise / learner error covariance (default {d.dart_scale})")
    parser.add_argument("--hidden", type=int_arg(1), nargs="+", default=None, metavar="W",
                        help=f"MLP widths (default {d.hidden})")
    parser.add_argument("--steps", type=int_arg(1), default=None,
                        help=f"Adam steps per fit (default {d.steps})")
    parser.add_argument("--batch-size", type=int_arg(1), default=None,
                        help=f"default {d.batch_size}")
    parser.add_argument("--lr", type=float_arg(0.0, 1.0, low_open=True), default=None,
                        help=f"Adam learning rate (default {d.lr})")
    parser.add_argument("--gain-weight", type=float_arg(0.0, 1e6), default=None,
                        help=f"Sobolev weight on the expert's gains, 0: off (default "
                             f"{d.gain_weight})")
    parser.add_argument("--final-weight", type=float_arg(0.0, 1e6, low_open=True),
                        default=None,
                        help="weight of the last steps' samples in the action loss "
                             "(docs/imitation.md#the-last-action-2026-12-21; default "
                             f"{d.final_weight})")
    parser.add_argument("--final-steps", type=int_arg(1), default=None,
                        help="how many of the last steps --final-weight weighs (default "
                             f"{d.final_steps})")
    parser.add_argument("--late-labels", type=int_arg(0), default=None, metavar="N",
                        help="mbcs: also label the learner's own late states on N training "
                             "instances with the expert's re-solve and refit ('mbcs-late'; "
                             "docs/imitation.md#the-end-of-the-horizon-2026-12-21; default "
                             f"{d.late_labels})")
    parser.add_argument("--late-from", type=float_arg(0.0, 0.99), default=None,
                        metavar="PHASE", help="the phase k/N from which --late-labels labels "
                                              f"(default {d.late_from})")
    parser.add_argument("--modes", type=int_arg(1), default=None,
                        help=f"mbcs: k of the k-means on the plans' angle paths (default "
                             f"{d.modes})")
    from arm_env.train.features import FEATURE_KINDS

    parser.add_argument("--features", choices=FEATURE_KINDS, default=None,
                        help="MLP inputs: the observation, or also task-space features, or "
                             "functions of the steps left, or those and the predicted "
                             "terminal miss (with the acceleration held too: "
                             "terminal_accel; docs/imitation.md#features; "
                             f"default {d.features})")
    parser.add_argument("--refuse-factor", type=float_arg(1.0, 1e12, low_open=True),
                        default=None, help=f"refuse states whose remaining optimal cost "
                                           f"exceeds this times J* (default {d.refuse_factor})")
    parser.add_argument("--expert-norm", action="store_true", default=None,
                        help="DAgger/DART: standardize with the initial plans' moments")
    parser.add_argument("--grow-steps", action="store_true", default=None,
                        help="DAgger/DART: Adam steps grow with the aggregate's size")
    parser.add_argument("--gate-relabel", action="store_true", default=None,
                        help="mbcs: refit the gate to the policy's own best mode on its "
                             "training instances (every mode rolled out)")
    parser.add_argument("--max-iter", type=int_arg(1), default=None,
                        help=f"iLQR iterations per label (default {d.max_iter})")
    parser.add_argument("--eval-episodes", type=int_arg(1), default=None,
                        help="evaluate on the first N suite instances of the task (default all)")
    parser.add_argument("--suite", default=d.suite, help="evaluation suite (default %(default)s)")
    parser.add_argument("--out", default=None, help=f"models and record (default {d.out})")
    parser.add_argument("--cache", default=None,
                        help=f"expert plans of the training instances (default {d.cache})")
    parser.add_argument("--tag", default=None,
                        help="a variant's name (methods <method>-<tag>, record <task>-<tag>.json)")
    parser.add_argument("--backend", choices=("serial", "ray"), default=None,
                        help="where the labelled episodes of a round run: in this process "
                             f"or as Ray jobs (default {d.backend}; the same records)")
    parser.add_argument("--workers", type=int_arg(1), default=None,
                        help=f"CPUs of a local Ray instance (default {d.workers})")
    parser.add_argument("--address", default=None,
                        help="join this Ray cluster instead of starting a local instance")
    parser.add_argument("--quick", action="store_true", help="seconds-long smoke run")
    parser.add_argument("--no-progress", action="store_true")
    return parser


_FIELDS = ("methods", "demos", "sobolev_demos", "pool", "seeds", "init_demos", "rounds",
           "dart_rounds", "episodes", "beta_decay", "dart_scale", "gain_weight",
           "final_weight", "final_steps", "late_labels", "late_from", "modes",
           "features", "hidden", "steps", "batch_size", "lr", "max_iter", "refuse_factor",
           "expert_norm", "grow_steps", "gate_relabel", "tag", "eval_episodes", "out",
           "cache", "backend", "workers", "address")


def config_from_args(args: argparse.Namespace) -> ImitationConfig:
    """``--quick`` (or the defaults), then every flag given explicitly."""
    base = ImitationConfig.quick() if args.quick else ImitationConfig()
    given = {f: getattr(args, f) for f in _FIELDS if getattr(args, f, None) is not None}
    given = {k: tuple(v) if isinstance(v, list) else v for k, v in given.items()}
    if args.quick:
        given.setdefault("out", "results/quick/dagger")
        given.setdefault("cache", "results/quick/dagger/plans")
    return dataclasses.replace(base, task=args.task, suite=args.suite,
                               progress=not args.no_progress, **given)


def run_from_args(args: argparse.Namespace) -> int:
    """Run from parsed arguments; one line per error."""
    try:
        cfg = config_from_args(args).validate()
        summary = run(cfg)
    except (FileNotFoundError, ValueError) as exc:
        print(f"arm-rod dagger: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {record_path(cfg)}: {len(summary['records'])} models, "
          f"{summary['wall_s']:.1f} s")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_env.train.dagger [options]`` (one numba and torch thread: ``run``
    calls :func:`arm_env.train.common.limit_threads`; the ``NUMBA_NUM_THREADS`` variable is
    not set in a running process, where numba refuses a change of it)."""
    return script_main("arm-rod dagger", __doc__, add_arguments, run_from_args, argv)


if __name__ == "__main__":
    raise SystemExit(main())
