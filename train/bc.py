"""Behaviour cloning of the iLQR expert from Minari demonstrations, in plain torch.

``python -m arm_env.train.bc --dataset arm/reach-point-expert-v0 --out results/bc.pt``

1. Load the transitions ``(o_k, u_k)`` of the first ``--max-episodes`` episodes of one or more
   Minari datasets written by :mod:`arm_env.train.demos` (goal observations: state, ``t/T`` and
   the task's goal vector, so one network serves every task instance).
2. Split by episode into training and validation sets (``--val-fraction``), so validation
   measures generalization to unseen task instances, not to unseen time steps.
3. Standardize observations and actions with the training set's mean and std (dimensions that
   never vary, e.g. the obstacle of an obstacle-free task, keep std 1).
4. Fit an MLP ``o -> u`` by mean squared error on the standardized actions with Adam; keep
   the weights of the best validation loss.
5. Save the weights, the normalization and the environment settings the policy expects
   (observation mode, ``dt``, horizon) to one file (atomically). :meth:`BCPolicy.load` gives
   back a policy with SB3's ``predict(obs, state=None, episode_start=None,
   deterministic=True) -> (actions, state)``, for a single or a batch of observations.

The model file holds only tensors, strings and numbers (``torch.save`` of plain containers;
settings and history as JSON text) and is read with ``torch.load(weights_only=True)``, so
loading a file never runs code: a file that holds anything else (a crafted pickle, or a model
of an older version of this script, which pickled numpy arrays) is refused with an error.

torch uses 1 thread. ``--quick`` trains a small network for a few epochs on the first
episodes (seconds on a CPU), for tests; flags given with ``--quick`` override its settings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import atomic_write
from arm_env.train.common import (
    float_arg,
    int_arg,
    limit_threads,
    script_main,
)
from arm_env.train.features import check_features, feature_net

BC_FORMAT = "arm-rod-bc-v2"
"""``format`` entry of a model file written by :meth:`BCPolicy.save`."""


@dataclasses.dataclass
class BCConfig:
    """Behaviour-cloning settings.

    Attributes:
        datasets: Minari dataset ids to learn from.
        out: where to save the model (``.pt``).
        max_episodes: use at most this many episodes per dataset (``None``: all).
        val_fraction: fraction of episodes held out for validation.
        hidden: hidden layer widths of the MLP.
        epochs: passes over the training set.
        batch_size: minibatch size (transitions).
        lr: Adam learning rate.
        weight_decay: Adam (L2) weight decay.
        seed: seed of the split, initialization and minibatches.
        progress: show a tqdm progress bar.
    """

    datasets: list[str] = dataclasses.field(default_factory=lambda: ["arm/reach-point-expert-v0"])
    out: str = "results/bc.pt"
    max_episodes: int | None = None
    val_fraction: float = 0.2
    hidden: tuple[int, ...] = (256, 256)
    epochs: int = 30
    batch_size: int = 512
    lr: float = 1e-3
    weight_decay: float = 0.0
    seed: int = 0
    progress: bool = True

    @classmethod
    def quick(cls, **overrides: Any) -> BCConfig:
        """A configuration that trains in seconds (tests, the README's smoke run)."""
        return cls(**{**QUICK, **overrides})

    def validate(self) -> BCConfig:
        """Raise ``ValueError`` naming the first setting out of range; return ``self``."""

        def integer(name: str, low: int, allow_none: bool = False) -> None:
            value = getattr(self, name)
            if value is None and allow_none:
                return
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                    or value < low:
                raise ValueError(f"BC setting {name} must be an integer >= {low}, got {value!r}")

        def number(name: str, ok: Any, want: str) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)) \
                    or not math.isfinite(value) or not ok(value):
                raise ValueError(f"BC setting {name} must be a finite number {want}, got "
                                 f"{value!r}")

        if isinstance(self.datasets, str) or not self.datasets or not all(
                isinstance(d, str) and d for d in self.datasets):
            raise ValueError(f"BC setting datasets must be a non-empty list of dataset ids, "
                             f"got {self.datasets!r}")
        if not isinstance(self.out, (str, Path)) or not str(self.out):
            raise ValueError(f"BC setting out must be a file path, got {self.out!r}")
        integer("max_episodes", 1, allow_none=True)
        integer("epochs", 1)
        integer("batch_size", 1)
        integer("seed", 0)
        number("val_fraction", lambda v: 0 <= v < 1, "in [0, 1)")
        number("lr", lambda v: v > 0, "> 0")
        number("weight_decay", lambda v: v >= 0, ">= 0")
        hidden = tuple(self.hidden) if isinstance(self.hidden, (list, tuple)) else None
        if hidden is None or not all(isinstance(w, (int, np.integer)) and not isinstance(
                w, bool) and w >= 1 for w in hidden):
            raise ValueError(f"BC setting hidden must be a list of layer widths >= 1, got "
                             f"{self.hidden!r}")
        return self


QUICK: dict[str, Any] = {"hidden": (64, 64), "epochs": 3, "batch_size": 256, "max_episodes": 8}
"""Settings of :meth:`BCConfig.quick` (``--quick``); any flag given explicitly wins."""


# ---------------------------------------------------------------------- data
@dataclasses.dataclass
class Demonstrations:
    """Transitions from Minari datasets: ``observations`` (T, d), ``actions`` (T, 3), and the
    episode each transition comes from (``episode`` (T,), running over all datasets)."""

    observations: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    env_kwargs: dict[str, Any]
    action_low: np.ndarray
    action_high: np.ndarray

    @property
    def n_episodes(self) -> int:
        return int(self.episode.max()) + 1 if self.episode.size else 0


def load_demonstrations(dataset_ids: Sequence[str],
                        max_episodes: int | None = None) -> Demonstrations:
    """Read ``(o_k, u_k)`` pairs (``o`` without its final entry) from Minari datasets."""
    import minari

    obs, acts, eps = [], [], []
    env_kwargs: dict[str, Any] = {}
    low = high = None
    count = 0
    for dataset_id in dataset_ids:
        try:
            dataset = minari.load_dataset(dataset_id)
        except (FileNotFoundError, ValueError) as exc:
            raise FileNotFoundError(
                f"cannot load Minari dataset {dataset_id!r} ({exc}); generate it with "
                f"`arm-rod demos` (MINARI_DATASETS_PATH={minari.storage.get_dataset_path()})"
            ) from exc
        spec = dataset.spec.env_spec
        kwargs = dict(spec.kwargs) if spec is not None else {}
        kwargs.pop("task", None)
        kwargs.pop("random_task", None)
        if env_kwargs and kwargs != env_kwargs:
            raise ValueError(f"datasets disagree on environment settings: {env_kwargs} vs "
                             f"{kwargs} ({dataset_id})")
        env_kwargs = kwargs
        space = dataset.action_space
        low, high = np.asarray(space.low), np.asarray(space.high)
        n = dataset.total_episodes if max_episodes is None else min(max_episodes,
                                                                     dataset.total_episodes)
        for episode in dataset.iterate_episodes(range(n)):
            o = np.asarray(episode.observations, dtype=np.float32)[:-1]
            obs.append(o)
            acts.append(np.asarray(episode.actions, dtype=np.float32))
            eps.append(np.full(len(o), count, dtype=np.int64))
            count += 1
    if count == 0:
        raise ValueError(f"no episodes in {list(dataset_ids)}")
    return Demonstrations(np.concatenate(obs), np.concatenate(acts), np.concatenate(eps),
                          env_kwargs, low, high)


def split_episodes(n_episodes: int, val_fraction: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Random split of episode indices into training and validation (>= 1 of each if n >= 2)."""
    order = rng.permutation(n_episodes)
    n_val = 0 if n_episodes < 2 else min(n_episodes - 1, max(1, round(val_fraction *
                                                                       n_episodes)))
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def _moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    mean = x.mean(0)
    std = x.std(0)
    std = np.where(std > 1e-6 * np.maximum(1.0, np.abs(mean)), std, 1.0)
    return mean.astype(np.float32), std.astype(np.float32)


# ---------------------------------------------------------------------- model
def build_mlp(in_dim: int, out_dim: int, hidden: Sequence[int]) -> Any:
    """``Linear -> SiLU`` blocks of widths ``hidden`` and a linear output layer."""
    import torch.nn as nn

    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.SiLU()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class BCPolicy:
    """A behaviour-cloned policy with the normalization it was trained with.

    ``predict`` follows stable-baselines3: observations of shape ``(d,)`` or ``(n, d)`` give
    actions ``(3,)`` or ``(n, 3)`` (clipped to the action space) and ``state`` back unchanged.
    A mode-gated model (``gate``, :mod:`arm_env.train.modes`) picks each episode's mode at
    its first observation and returns the modes as ``state``, to be passed back with
    ``episode_start`` like a recurrent policy's.

    Attributes:
        env_kwargs: environment settings the policy expects (``observation``, ``dt``, ...).
    """

    def __init__(self, net: Any, obs_mean: np.ndarray, obs_std: np.ndarray,
                 act_mean: np.ndarray, act_std: np.ndarray, action_low: np.ndarray,
                 action_high: np.ndarray, env_kwargs: dict[str, Any] | None = None,
                 meta: dict[str, Any] | None = None, gate: Any = None) -> None:
        self.net = net.eval()
        self.gate = gate  # a ModeGate (arm_env.train.modes) or None
        self.obs_mean, self.obs_std = np.asarray(obs_mean), np.asarray(obs_std)
        self.act_mean, self.act_std = np.asarray(act_mean), np.asarray(act_std)
        self.action_low, self.action_high = np.asarray(action_low), np.asarray(action_high)
        self.env_kwargs = dict(env_kwargs or {})
        self.meta = dict(meta or {})

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions for ``observation`` (single ``(d,)`` or batched ``(n, d)``)."""
        import torch

        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        dim = int(np.size(self.obs_mean)) - (self.gate.n_modes if self.gate else 0)
        if obs.ndim not in (1, 2) or obs.shape[-1] != dim:
            mode = self.env_kwargs.get("observation", "?")
            raise ValueError(f"this BC model takes observations of shape ({dim},) or (n, {dim}) "
                             f"(observation={mode!r}), got shape {obs.shape}")
        obs = np.atleast_2d(obs)
        if self.gate is not None:
            state = self._modes(obs, state, episode_start)
            obs = np.concatenate([obs, self.gate.one_hot(state)], axis=1)
        z = (obs - self.obs_mean) / self.obs_std
        with torch.no_grad():
            out = self.net(torch.from_numpy(z.astype(np.float32))).numpy()
        act = np.clip(out * self.act_std + self.act_mean, self.action_low, self.action_high)
        act = act.astype(np.float32)
        return (act[0] if single else act), state

    def _modes(self, obs: np.ndarray, state: Any, episode_start: Any) -> np.ndarray:
        """The mode of each of the ``n`` episodes: the gate's on the episode's first
        observation (``state`` None or ``episode_start`` set), else the one in ``state``
        (docs/imitation.md#the-plans-fall-into-modes)."""
        n = len(obs)
        if state is None:
            return self.gate.modes(obs)
        modes = np.array(state).reshape(-1)
        if modes.shape != (n,) or modes.dtype.kind not in "iu" \
                or np.any((modes < 0) | (modes >= self.gate.n_modes)):
            raise ValueError(f"state must be the modes (ints in [0, {self.gate.n_modes})) of "
                             f"the {n} episodes that predict returned, got {state!r}")
        start = np.zeros(n, dtype=bool) if episode_start is None else \
            np.asarray(episode_start, dtype=bool).reshape(-1)
        if start.shape not in ((1,), (n,)):
            raise ValueError(f"episode_start must have 1 or {n} entries, got {start.shape}")
        start = np.broadcast_to(start, (n,))
        modes = modes.astype(np.int64)
        if start.any():
            modes[start] = self.gate.modes(obs[start])
        return modes

    def save(self, path: str | Path) -> Path:
        """Save weights, normalization and settings to ``path`` (atomically).

        The file holds only tensors, strings, numbers and lists (settings and history as JSON
        text), so :meth:`load` reads it with ``torch.load(weights_only=True)``.
        """
        import torch

        def tensor(x: np.ndarray) -> Any:
            return torch.from_numpy(np.array(x, dtype=np.float64 if np.asarray(x).dtype ==
                                             np.float64 else np.float32))

        payload = {
            "format": BC_FORMAT,
            "state_dict": {k: v.detach().cpu().clone() for k, v in
                           self.net.state_dict().items()},
            "hidden": [int(w) for w in self.meta.get("hidden", [])],
            "obs_mean": tensor(self.obs_mean), "obs_std": tensor(self.obs_std),
            "act_mean": tensor(self.act_mean), "act_std": tensor(self.act_std),
            "action_low": tensor(self.action_low), "action_high": tensor(self.action_high),
            "env_kwargs_json": json.dumps(_jsonable(self.env_kwargs)),
            "meta_json": json.dumps(_jsonable(self.meta)),
        }
        if self.gate is not None:
            payload.update(self.gate.payload())
        return atomic_write(path, lambda p: torch.save(payload, p))

    @classmethod
    def load(cls, path: str | Path) -> BCPolicy:
        """Load a policy saved by :meth:`save`; never runs code from the file.

        Raises:
            FileNotFoundError: ``path`` does not exist.
            ValueError: ``path`` is not a model file of this format (``torch.load`` with
                ``weights_only=True`` refuses anything but tensors and plain containers, so a
                crafted pickle is refused before any of it runs).
        """
        import pickle

        import torch

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"BC model {path} not found" if not path.exists()
                                    else f"BC model {path} is not a file")
        try:
            with warnings.catch_warnings():  # torch warns about foreign pickle protocols
                warnings.simplefilter("ignore")
                payload = torch.load(path, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError:
            raise ValueError(
                f"not a BC model file: {path} holds objects other than tensors and plain "
                f"containers; loading them would need pickle, which can run code, so the file "
                f"is refused (a model written by an older version of arm_env.train.bc: "
                f"retrain it with `arm-rod bc`)") from None
        except Exception as exc:  # torch's readers: truncated, empty or foreign files
            text = str(exc).strip()
            reason = text.splitlines()[0] if text and not isinstance(exc, KeyError) else \
                "not a torch.save file"
            raise ValueError(f"not a BC model file: {path} ({reason})") from None
        return cls._from_payload(payload, path)

    @classmethod
    def _from_payload(cls, payload: Any, path: Path) -> BCPolicy:
        """Check every entry of a loaded model file and build the policy."""
        import torch

        def bad(why: str) -> ValueError:
            return ValueError(f"not a BC model file of arm_env.train.bc: {path} ({why})")

        if not isinstance(payload, dict) or not isinstance(payload.get("format"), str):
            raise bad("no 'format' entry")
        if payload["format"] != BC_FORMAT:
            raise bad(f"format {payload['format']!r}, this version reads {BC_FORMAT!r}")
        vectors = {}
        for key in ("obs_mean", "obs_std", "act_mean", "act_std", "action_low", "action_high"):
            value = payload.get(key)
            if not isinstance(value, torch.Tensor) or value.ndim != 1 \
                    or not value.is_floating_point():
                raise bad(f"{key} is not a 1-D float tensor")
            vectors[key] = value.numpy().copy()
            if not np.all(np.isfinite(vectors[key])):
                raise bad(f"{key} is not finite")
        obs_dim, act_dim = len(vectors["obs_mean"]), len(vectors["act_mean"])
        if len(vectors["obs_std"]) != obs_dim or any(
                len(vectors[k]) != act_dim for k in ("act_std", "action_low", "action_high")):
            raise bad("normalization vectors of inconsistent lengths")
        if np.any(vectors["obs_std"] <= 0) or np.any(vectors["act_std"] <= 0):
            raise bad("a normalization std is not positive")
        hidden = payload.get("hidden")
        if not isinstance(hidden, list) or not all(
                isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in hidden):
            raise bad("hidden is not a list of layer widths")
        state = payload.get("state_dict")
        if not isinstance(state, dict) or not all(
                isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
            raise bad("state_dict is not a dict of tensors")
        texts = {}
        for key in ("env_kwargs_json", "meta_json"):
            try:
                texts[key] = json.loads(payload.get(key))
            except (TypeError, ValueError):
                raise bad(f"{key} is not JSON text") from None
            if not isinstance(texts[key], dict):
                raise bad(f"{key} is not a JSON object")
        try:
            features = check_features(texts["meta_json"].get("features"), "meta 'features'")
            net = feature_net(features, build_mlp, obs_dim, act_dim, hidden,
                              vectors["obs_mean"], vectors["obs_std"])
        except ValueError as exc:
            raise bad(str(exc)) from None
        try:
            net.load_state_dict(state)
        except RuntimeError as exc:
            kind = f" with {features['kind']} features" if features else ""
            raise bad(f"weights do not fit an MLP {obs_dim} -> {hidden} -> {act_dim}{kind}: "
                      f"{str(exc).splitlines()[0]}") from None
        gate = None
        if "gate_n_modes" in payload:
            from arm_env.train.modes import ModeGate

            m = payload["gate_n_modes"]
            if not (isinstance(m, int) and 1 <= m < obs_dim):
                raise bad("gate_n_modes is not an int below the observation size")
            try:
                gate = ModeGate.from_payload(payload, obs_dim - m)
            except ValueError as exc:
                raise bad(str(exc)) from None
        return cls(net, vectors["obs_mean"].astype(np.float32),
                   vectors["obs_std"].astype(np.float32), vectors["act_mean"].astype(np.float32),
                   vectors["act_std"].astype(np.float32), vectors["action_low"],
                   vectors["action_high"], texts["env_kwargs_json"], texts["meta_json"], gate)


# ---------------------------------------------------------------------- training
def train(cfg: BCConfig) -> tuple[BCPolicy, dict[str, Any]]:
    """Train a :class:`BCPolicy` on ``cfg.datasets`` and save it to ``cfg.out``.

    Returns:
        the policy and a summary (losses per epoch, sizes, wall time).
    """
    cfg.validate()
    limit_threads(1)
    import torch
    from tqdm.auto import tqdm

    t_start = time.perf_counter()
    demos = load_demonstrations(cfg.datasets, cfg.max_episodes)
    rng = np.random.default_rng(cfg.seed)
    torch.manual_seed(cfg.seed)
    train_eps, val_eps = split_episodes(demos.n_episodes, cfg.val_fraction, rng)
    train_mask = np.isin(demos.episode, train_eps)
    obs_mean, obs_std = _moments(demos.observations[train_mask])
    act_mean, act_std = _moments(demos.actions[train_mask])
    z_obs = torch.from_numpy((demos.observations - obs_mean) / obs_std)
    z_act = torch.from_numpy((demos.actions - act_mean) / act_std)
    idx_train = np.flatnonzero(train_mask)
    idx_val = np.flatnonzero(~train_mask)

    net = build_mlp(z_obs.shape[1], z_act.shape[1], cfg.hidden)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    steps_per_epoch = max(1, math.ceil(len(idx_train) / cfg.batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.epochs * steps_per_epoch)

    def val_loss() -> float:
        if not len(idx_val):
            return float("nan")
        net.eval()
        with torch.no_grad():
            loss = torch.mean((net(z_obs[idx_val]) - z_act[idx_val]) ** 2).item()
        net.train()
        return loss

    history: list[dict[str, float]] = []
    best = (math.inf, None)
    bar = tqdm(total=cfg.epochs * steps_per_epoch, desc="bc", unit="batch",
               disable=not cfg.progress, dynamic_ncols=True)
    net.train()
    for epoch in range(cfg.epochs):
        perm = rng.permutation(idx_train)
        total, count = 0.0, 0
        for start in range(0, len(perm), cfg.batch_size):
            batch = torch.from_numpy(perm[start:start + cfg.batch_size])
            loss = torch.mean((net(z_obs[batch]) - z_act[batch]) ** 2)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(batch)
            count += len(batch)
            bar.update(1)
        v = val_loss()
        history.append({"epoch": epoch + 1, "train_loss": total / count, "val_loss": v})
        bar.set_postfix(train=f"{total / count:.4f}", val=f"{v:.4f}")
        score = v if math.isfinite(v) else total / count
        if score < best[0]:
            best = (score, {k: t.detach().clone() for k, t in net.state_dict().items()})
    bar.close()
    if best[1] is not None:
        net.load_state_dict(best[1])
    meta = {"hidden": list(cfg.hidden), "datasets": list(cfg.datasets),
            "episodes_train": len(train_eps), "episodes_val": len(val_eps),
            "transitions": len(demos.actions), "config": _jsonable(dataclasses.asdict(cfg)),
            "history": history}
    policy = BCPolicy(net, obs_mean, obs_std, act_mean, act_std, demos.action_low,
                      demos.action_high, demos.env_kwargs, meta)
    policy.save(cfg.out)
    wall = time.perf_counter() - t_start
    summary = {"out": cfg.out, "wall_s": wall, "best_val_loss": best[0], **{
        k: meta[k] for k in ("episodes_train", "episodes_val", "transitions")},
        "history": history}
    return policy, summary


def _jsonable(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=lambda o: list(o) if isinstance(o, tuple)
                                 else str(o)))


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the behaviour-cloning options to ``parser``.

    Flags that ``--quick`` changes default to ``None`` here, so that a flag given explicitly
    wins over the quick setting (:func:`config_from_args`).
    """
    d = BCConfig()

    def dflt(name: str) -> str:
        full = getattr(d, name)
        full = " ".join(map(str, full)) if isinstance(full, tuple) else full
        if name in QUICK:
            q = QUICK[name]
            q = " ".join(map(str, q)) if isinstance(q, tuple) else q
            return f"default {full}; --quick: {q}"
        return f"default {full}"

    parser.add_argument("--dataset", "-d", action="append", dest="datasets",
                        help=f"Minari dataset id (repeatable; default {d.datasets[0]})")
    parser.add_argument("--out", default=d.out, help="model file (default %(default)s)")
    parser.add_argument("--max-episodes", type=int_arg(1), default=None, metavar="N",
                        help="use at most N episodes per dataset (default all; --quick: "
                             f"{QUICK['max_episodes']})")
    parser.add_argument("--val-fraction", type=float_arg(0.0, 1.0, high_open=True),
                        default=None, metavar="F",
                        help=f"fraction of episodes held out, in [0, 1) ({dflt('val_fraction')})")
    parser.add_argument("--hidden", type=int_arg(1), nargs="+", default=None, metavar="W",
                        help=f"hidden layer widths ({dflt('hidden')})")
    parser.add_argument("--epochs", type=int_arg(1), default=None, help=dflt("epochs"))
    parser.add_argument("--batch-size", type=int_arg(1), default=None,
                        help=dflt("batch_size"))
    parser.add_argument("--lr", type=float_arg(0.0, low_open=True), default=None,
                        help=f"Adam learning rate, > 0 ({dflt('lr')})")
    parser.add_argument("--weight-decay", type=float_arg(0.0), default=None,
                        help=f"Adam weight decay, >= 0 ({dflt('weight_decay')})")
    parser.add_argument("--seed", type=int_arg(0), default=None, help=dflt("seed"))
    parser.add_argument("--quick", action="store_true",
                        help="seconds-long smoke run: small network, few epochs and episodes "
                             "(explicit flags override these)")
    parser.add_argument("--no-progress", action="store_true")
    return parser


_FLAG_FIELDS = ("max_episodes", "val_fraction", "hidden", "epochs", "batch_size", "lr",
                "weight_decay", "seed")


def config_from_args(args: argparse.Namespace) -> BCConfig:
    """Build a :class:`BCConfig` from parsed arguments: ``--quick`` (or the full defaults),
    then every flag given explicitly on top."""
    base = BCConfig.quick() if args.quick else BCConfig()
    given: dict[str, Any] = {f: getattr(args, f, None) for f in _FLAG_FIELDS}
    given = {k: (tuple(v) if k == "hidden" else v) for k, v in given.items() if v is not None}
    return dataclasses.replace(base, datasets=args.datasets or BCConfig().datasets,
                               out=args.out, progress=not args.no_progress, **given)


def run_from_args(args: argparse.Namespace) -> int:
    """Train from parsed arguments and print a summary."""
    try:
        _, summary = train(config_from_args(args))
    except (FileNotFoundError, ValueError) as exc:
        print(f"arm-rod bc: error: {exc}", file=sys.stderr)
        return 2
    print(f"saved {summary['out']}: {summary['transitions']} transitions "
          f"({summary['episodes_train']} train / {summary['episodes_val']} val episodes), "
          f"best val loss {summary['best_val_loss']:.4g}, {summary['wall_s']:.1f} s")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_env.train.bc [options]``."""
    return script_main("arm-rod bc", __doc__, add_arguments, run_from_args, argv)


if __name__ == "__main__":
    raise SystemExit(main())
