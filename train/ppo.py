"""PPO (stable-baselines3) on ArmHoldingRod-v0, with rl-zoo3-style hyperparameters.

``python -m arm_env.train.ppo --task reach_point --out results/ppo/reach_point``

1. Hyperparameters come from ``train/ppo.yaml`` (one entry per task; ``--quick`` overlays its
   ``quick`` entry; ``--timesteps`` overrides the budget).
2. Training environments: ``n_envs`` copies of ``ArmHoldingRod-v0`` with ``random_task=True``
   and goal observations, acting every ``dt = 1e-2`` s (``N = 100``; the cost (3.5) is
   discretized at that ``dt``, so the return is still ``-J``), actions rescaled to
   ``[-1, 1]`` (gymnasium ``RescaleAction``) from ``+-action_bound``, in a ``DummyVecEnv``
   with ``Monitor`` and ``VecNormalize`` (observations and rewards).
3. ``EvalCallback`` evaluates the deterministic policy on separately seeded environments
   (normalization synced, rewards unnormalized) and keeps ``best_model.zip``;
   ``CheckpointCallback`` saves the model and the normalization statistics periodically;
   ``progress_bar=True`` shows a rich progress bar.
4. Written to ``--out``: ``model.zip`` (final), ``best_model.zip``, ``vecnormalize.pkl``,
   ``meta.json`` (settings for evaluation: environment kwargs, action scaling, timesteps/s),
   ``checkpoints/``, ``eval/``, ``curve.json`` and ``curve.png`` (training and evaluation
   returns). The run is written into a fresh hidden folder beside ``--out`` and swapped in
   whole when complete (:func:`arm_env.atomic.atomic_dir`): a failed or interrupted run leaves
   the previous run's folder as it was, never half old, half new. ``--out`` is replaced, so
   it must be a PPO run folder (or new, or empty); any other folder is refused.

:class:`SB3Policy` loads such a folder (or any SB3 ``.zip``: PPO, SAC, TD3, A2C, DQN, or an
sb3-contrib algorithm if installed, read from the zip's ``data`` entry) as a policy on the
*unscaled* environment: it normalizes observations, maps actions back to N·m/s and, through
``control_dt``, tells an evaluator to hold each action ``control_dt / dt`` fine steps.

Loading runs code: an SB3 model (``.zip``) and a ``VecNormalize`` file (``.pkl``) are
SB3's own formats, pickles, and run code when loaded, as any pickle does. Load them only
from a source you trust. :class:`SB3Policy` loads the model from the path it is given and
``VecNormalize`` statistics from fixed names in that model's run folder only (the folder
given, or the folder of the ``.zip`` given; see :func:`find_vecnormalize`), never from
anywhere else. torch uses 1 thread.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
import warnings
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.atomic import atomic_dir, atomic_write, recover_dir
from arm_env.train.common import (
    ENV_ID,
    int_arg,
    limit_threads,
    make_env,
    repo_path,
    require_file,
    save_figure,
    script_main,
    write_json,
)
from arm_env.train.features import (
    N_FEATURES,
    N_TARGET_STATE_FEATURES,
    N_TERMINAL_FEATURES,
    OBS_DIM,
)

CONFIG_PATH = Path(__file__).with_name("ppo.yaml")
NON_PPO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "eval_freq",
                "n_eval_episodes", "checkpoint_freq")
RUN_FILES = frozenset({"model.zip", "best_model.zip", "vecnormalize.pkl", "meta.json",
                       "checkpoints", "eval", "curve.json", "curve.png"})
"""What :func:`train` writes to its output folder (a folder holding anything else is not
replaced)."""
META_FORMAT = "arm-rod-sb3-v1"
_POSITIVE_INT_KEYS = ("n_envs", "eval_freq", "n_eval_episodes", "checkpoint_freq")


def load_hyperparams(task: str, quick: bool = False,
                     path: str | Path = CONFIG_PATH) -> dict[str, Any]:
    """Hyperparameters of ``task`` from ``ppo.yaml`` (``quick`` overlays the quick entry).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: the file is not YAML, has no entry for ``task``, or a setting that is not
            a PPO argument is missing or out of range (the message names file, task and key).
    """
    import yaml

    path = require_file(path, "PPO hyperparameter file")
    try:
        table = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise ValueError(f"PPO hyperparameter file {path} is not valid YAML{where}: "
                         f"{getattr(exc, 'problem', None) or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"PPO hyperparameter file {path} is not UTF-8 text") from None
    if not isinstance(table, dict):
        raise ValueError(f"PPO hyperparameter file {path} must map task names to settings")
    if task not in table or task in ("default", "quick"):
        names = [k for k in table if k not in ("default", "quick")]
        raise ValueError(f"no PPO hyperparameters for task {task!r} in {path}; have {names}")
    if not isinstance(table[task], dict):
        raise ValueError(f"{path}: the entry {task!r} is not a mapping of settings")
    hp = dict(table[task])
    if quick:
        overlay = table.get("quick") or {}
        if not isinstance(overlay, dict):
            raise ValueError(f"{path}: the entry 'quick' is not a mapping of settings")
        hp.update(overlay)
    _check_hyperparams(hp, f"{path} ({task}{', quick' if quick else ''})")
    return hp


def _check_hyperparams(hp: dict[str, Any], where: str) -> None:
    """The settings :func:`train` itself reads (not PPO's own) exist and are in range."""
    for key in ("n_timesteps", "env_kwargs", *_POSITIVE_INT_KEYS):
        if key not in hp:
            raise ValueError(f"{where}: missing setting {key!r}")
    for key in _POSITIVE_INT_KEYS:
        v = hp[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{where}: {key} must be an integer >= 1, got {v!r}")
    v = hp["n_timesteps"]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 1:
        raise ValueError(f"{where}: n_timesteps must be a number >= 1, got {v!r}")
    if not isinstance(hp["env_kwargs"], dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping, got {hp['env_kwargs']!r}")
    if hp.get("normalize") not in (None, False, True) and not isinstance(hp["normalize"], dict):
        raise ValueError(f"{where}: normalize must be false or VecNormalize arguments, got "
                         f"{hp['normalize']!r}")
    if hp.get("policy_kwargs") is not None and not isinstance(hp["policy_kwargs"], dict):
        raise ValueError(f"{where}: policy_kwargs must be a mapping")


def make_train_env(env_kwargs: dict[str, Any], task: str) -> Any:
    """One training environment: ``ArmHoldingRod-v0`` with actions rescaled to ``[-1, 1]``."""
    import gymnasium as gym
    from gymnasium.wrappers import RescaleAction

    import arm_env  # noqa: F401

    env = gym.make(ENV_ID, task=task, **env_kwargs)
    return RescaleAction(env, -1.0, 1.0)


def _policy_kwargs(raw: dict[str, Any] | None) -> dict[str, Any]:
    import torch.nn as nn

    kwargs = dict(raw or {})
    acts = {"tanh": nn.Tanh, "relu": nn.ReLU, "silu": nn.SiLU, "elu": nn.ELU}
    if isinstance(kwargs.get("activation_fn"), str):
        name = kwargs["activation_fn"].lower()
        if name not in acts:
            raise ValueError(f"policy_kwargs.activation_fn {kwargs['activation_fn']!r} is not "
                             f"one of {sorted(acts)}")
        kwargs["activation_fn"] = acts[name]
    return kwargs


def check_run_folder(out: str | Path) -> Path:
    """``out`` as a :class:`Path` if :func:`train` may replace it: missing, empty, or holding
    only what a PPO run writes (:data:`RUN_FILES`); else a ``ValueError`` naming it."""
    out = Path(out)
    recover_dir(out)
    if not out.exists():
        return out
    if not out.is_dir():
        raise NotADirectoryError(f"output folder {out} exists and is not a folder")
    extra = sorted(p.name for p in out.iterdir() if p.name not in RUN_FILES)
    if extra:
        shown = ", ".join(extra[:5]) + (", ..." if len(extra) > 5 else "")
        raise ValueError(f"output folder {out} holds files a PPO run does not write ({shown}); "
                         f"a run replaces the whole folder, so choose a new --out or remove "
                         f"them")
    return out


def train(task: str = "reach_point", out: str | Path = "results/ppo/reach_point",
          quick: bool = False, timesteps: int | None = None, seed: int = 0,
          progress: bool = True, config_path: str | Path = CONFIG_PATH) -> dict[str, Any]:
    """Train PPO on ``task``; write the model, normalization, checkpoints and curve to ``out``.

    Every file of the run goes into a fresh hidden folder beside ``out``, swapped in for
    ``out`` whole when the run completes (:func:`arm_env.atomic.atomic_dir`); on any error the
    previous ``out`` stays as it was and the fresh folder is removed.

    Returns:
        summary dict (timesteps, wall time, timesteps/s, final evaluation return, paths).
    """
    limit_threads(1)
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CallbackList,
        CheckpointCallback,
        EvalCallback,
    )
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from arm_env.tasks import TASK_NAMES

    if task not in TASK_NAMES:
        raise ValueError(f"unknown task {task!r}; choose one of {list(TASK_NAMES)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    hp = load_hyperparams(task, quick, config_path)
    raw = timesteps if timesteps is not None else hp["n_timesteps"]
    if isinstance(raw, bool) or not isinstance(raw, (int, float, np.number)) \
            or not math.isfinite(raw) or int(raw) < 1:
        raise ValueError(f"timesteps must be an integer >= 1, got {raw!r}")
    n_timesteps = int(raw)
    out = check_run_folder(out)
    env_kwargs = dict(hp["env_kwargs"])
    n_envs = int(hp["n_envs"])
    where = f"{config_path} ({task})"

    def vec(n: int, seed_: int) -> Any:
        return make_vec_env(make_train_env, n_envs=n, seed=seed_,
                            env_kwargs={"env_kwargs": env_kwargs, "task": task},
                            vec_env_cls=DummyVecEnv)

    norm = hp.get("normalize") or None
    norm = {} if norm is True else norm
    try:
        venv = vec(n_envs, seed)
        eval_env = vec(1, seed + 10_000)
        if norm is not None:
            venv = VecNormalize(venv, gamma=hp.get("gamma", 0.99), **norm)
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in norm.items() if k != "norm_reward"})
        ppo_kwargs = {k: v for k, v in hp.items() if k not in NON_PPO_KEYS}
        ppo_kwargs["policy_kwargs"] = _policy_kwargs(ppo_kwargs.get("policy_kwargs"))
        model = PPO(hp.get("policy", "MlpPolicy"), venv, seed=seed, verbose=0, device="cpu",
                    **ppo_kwargs)
    except (TypeError, ValueError) as exc:  # a setting SB3 or the environment refuses
        raise ValueError(f"{where}: {str(exc).splitlines()[0]}") from None

    curve: dict[str, list[float]] = {"train_timesteps": [], "train_return": [],
                                     "eval_timesteps": [], "eval_return": []}

    class ReturnLogger(BaseCallback):
        """Collects the return of every finished training episode (from Monitor)."""

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                if "episode" in info:
                    curve["train_timesteps"].append(float(self.num_timesteps))
                    curve["train_return"].append(float(info["episode"]["r"]))
            return True

    # SB3's default logger makes an empty SB3-<date> folder in the temp dir on every learn()
    model.set_logger(Logger(folder=None, output_formats=[]))
    per_env = lambda freq: max(1, int(freq) // n_envs)  # noqa: E731
    with atomic_dir(out) as run:
        eval_cb = EvalCallback(eval_env, n_eval_episodes=int(hp["n_eval_episodes"]),
                               eval_freq=per_env(hp["eval_freq"]), deterministic=True,
                               best_model_save_path=str(run), log_path=str(run / "eval"),
                               verbose=0)
        ckpt_cb = CheckpointCallback(save_freq=per_env(hp["checkpoint_freq"]),
                                     save_path=str(run / "checkpoints"), name_prefix="ppo",
                                     save_vecnormalize=norm is not None)
        t0 = time.perf_counter()
        model.learn(total_timesteps=n_timesteps,
                    callback=CallbackList([ReturnLogger(), eval_cb, ckpt_cb]),
                    progress_bar=progress)
        wall = time.perf_counter() - t0
        if eval_cb.evaluations_timesteps:
            curve["eval_timesteps"] = [float(t) for t in eval_cb.evaluations_timesteps]
            curve["eval_return"] = [float(np.mean(r)) for r in eval_cb.evaluations_results]

        atomic_write(run / "model.zip", lambda p: model.save(p))
        if norm is not None:
            atomic_write(run / "vecnormalize.pkl", lambda p: venv.save(p))
        low, high = -float(env_kwargs.get("action_bound", 1000.0)), float(
            env_kwargs.get("action_bound", 1000.0))
        meta = {
            "format": META_FORMAT, "algo": "PPO", "env_id": ENV_ID, "task": task,
            "env_kwargs": env_kwargs, "observation": env_kwargs.get("observation", "state"),
            "control_dt": float(env_kwargs.get("dt", 1e-3)), "action_low": low,
            "action_high": high, "action_rescaled": True, "normalize": norm is not None,
            "timesteps": int(model.num_timesteps), "wall_s": wall,
            "timesteps_per_s": model.num_timesteps / wall, "seed": seed, "quick": quick,
            "hyperparams": {k: v for k, v in hp.items() if k != "policy_kwargs"},
        }
        write_json(run / "meta.json", meta)
        write_json(run / "curve.json", curve)
        plot_curve(curve, run / "curve.png", title=f"PPO on {ENV_ID} ({task})")
    venv.close()
    eval_env.close()
    return {"out": str(out), "timesteps": int(model.num_timesteps), "wall_s": wall,
            "timesteps_per_s": model.num_timesteps / wall,
            "final_eval_return": curve["eval_return"][-1] if curve["eval_return"] else None}


def plot_curve(curve: dict[str, list[float]], path: str | Path, title: str = "") -> Path:
    """Training curve: episode returns of training (dots) and evaluation (line)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    if curve["train_return"]:
        ax.plot(curve["train_timesteps"], curve["train_return"], ".", ms=2, alpha=0.4,
                label="training episodes")
    if curve["eval_return"]:
        ax.plot(curve["eval_timesteps"], curve["eval_return"], "o-", label="evaluation mean")
    ax.set_xlabel("timesteps")
    ax.set_ylabel("return = -J (3.5)")
    ax.set_yscale("symlog")
    ax.set_title(title)
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    try:
        return save_figure(fig, path, dpi=120)
    finally:
        plt.close(fig)


# ---------------------------------------------------------------------- loading SB3 models
SB3_ALGORITHMS: dict[str, tuple[str, str]] = {
    **{n.lower(): ("stable_baselines3", n) for n in ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3")},
    **{n.lower(): ("sb3_contrib", n) for n in ("ARS", "CrossQ", "MaskablePPO", "QRDQN",
                                               "RecurrentPPO", "TQC", "TRPO")},
    "ppo_lstm": ("sb3_contrib", "RecurrentPPO"),  # rl-zoo3's name
    "ppo_mask": ("sb3_contrib", "MaskablePPO"),
}
"""Algorithm names (lower case) -> (package, class) that :class:`SB3Policy` can load."""


class MissingNormalizationWarning(UserWarning):
    """An SB3 model is loaded without the ``VecNormalize`` statistics it was trained with."""


def algorithm_class(name: str) -> type:
    """The SB3 (or sb3-contrib) algorithm class called ``name`` (case-insensitive)."""
    import importlib

    key = name.lower().replace("-", "_")
    if key not in SB3_ALGORITHMS:
        raise ValueError(f"unknown SB3 algorithm {name!r}; known: "
                         f"{', '.join(sorted({c for _, c in SB3_ALGORITHMS.values()}))}")
    package, cls = SB3_ALGORITHMS[key]
    try:
        module = importlib.import_module(package)
    except ImportError:
        raise ValueError(f"{cls} models need the package {package.replace('_', '-')} "
                         f"(pip install {package.replace('_', '-')})") from None
    return getattr(module, cls)


def read_sb3_data(path: str | Path) -> dict[str, Any]:
    """The ``data`` entry of an SB3 ``.zip`` as plain JSON (nothing in it is unpickled)."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            raw = zf.read("data")
    except (zipfile.BadZipFile, KeyError, OSError):
        raise ValueError(f"not an SB3 model file: {path} (SB3 saves a zip with a 'data' "
                         f"entry)") from None
    try:
        data = json.loads(raw)
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"not an SB3 model file: {path} (its 'data' entry is not JSON)") \
            from None
    if not isinstance(data, dict):
        raise ValueError(f"not an SB3 model file: {path} (its 'data' entry is not an object)")
    return data


def detect_algorithm(data: dict[str, Any], path: str | Path = "model") -> str:
    """The algorithm of a saved SB3 model from its ``data`` entry (no unpickling).

    The module of the policy class names the algorithm (``stable_baselines3.sac.policies``:
    SAC; ``sb3_contrib.tqc.policies``: TQC). PPO, A2C and TRPO share
    ``stable_baselines3.common.policies``; their saved settings tell them apart
    (``cg_max_steps``: TRPO, ``clip_range``: PPO, else A2C). DDPG uses TD3's policy and
    loads as TD3 (the same network and ``predict``).
    """
    policy = data.get("policy_class")
    module = policy.get("__module__", "") if isinstance(policy, dict) else ""
    parts = str(module).split(".")
    if len(parts) >= 3 and parts[0] in ("stable_baselines3", "sb3_contrib"):
        sub = parts[1]
        if sub == "common":
            if parts[2] == "recurrent":
                return "RecurrentPPO"
            if parts[2] == "maskable":
                return "MaskablePPO"
            if "cg_max_steps" in data:
                return "TRPO"
            if "clip_range" in data:
                return "PPO"
            if "gae_lambda" in data:
                return "A2C"
        elif sub.replace("ppo_recurrent", "recurrentppo") in SB3_ALGORITHMS:
            return SB3_ALGORITHMS[sub.replace("ppo_recurrent", "recurrentppo")][1]
    raise ValueError(f"cannot tell the algorithm of SB3 model {path} from its data (policy "
                     f"module {module!r}); name it: --policy NAME=ALGO:{path} (e.g. SAC:...)")


def _check_spaces(data: dict[str, Any], path: Path) -> None:
    """The saved spaces fit ArmHoldingRod-v0 (9 or 17 observations, 3 continuous actions)."""

    def shape(key: str) -> tuple[str, Any]:
        space = data.get(key)
        if not isinstance(space, dict):
            return "", None
        return str(space.get(":type:", "")), space.get("_shape")

    obs_type, obs_shape = shape("observation_space")
    act_type, act_shape = shape("action_space")
    if obs_shape is not None and obs_shape not in (
            [9], [17], [OBS_DIM + N_FEATURES], [OBS_DIM + N_TARGET_STATE_FEATURES],
            [OBS_DIM + N_FEATURES + N_TERMINAL_FEATURES]):
        raise ValueError(f"SB3 model {path} observes shape {tuple(obs_shape)}; {ENV_ID} "
                         f"observes 9 values (observation='state') or 17 ('goal'), or 34 "
                         f"with the kinematic features (KinematicObservation), 40 with "
                         f"reach_state's (TargetStateObservation), 48 with the terminal "
                         f"miss too (TerminalObservation)")
    if act_shape is not None and (act_shape != [3] or "Box" not in act_type):
        raise ValueError(f"SB3 model {path} acts in {act_type or 'a space'} of shape "
                         f"{tuple(act_shape)}; {ENV_ID} takes 3 continuous torque rates")


def _zoo_names(model_file: Path) -> list[str]:
    """Names rl-zoo3 gives the statistics sub-folder of a run: the environment id, which is
    also the final model's file name (``<ENV_ID>.zip``) and the run folder's
    (``<ENV_ID>_<n>``)."""
    names = [ENV_ID]
    stem = model_file.stem
    if stem not in ("model", "best_model") and not re.fullmatch(r".+_\d+_steps", stem):
        names.append(stem)
    run = re.fullmatch(r"(.+)_\d+", model_file.parent.name)
    if run:
        names.append(run[1])
    return [n for n in dict.fromkeys(names) if n not in ("", ".", "..")]


def vecnormalize_candidates(model_file: str | Path) -> list[Path]:
    """Where :class:`SB3Policy` looks for the ``VecNormalize`` statistics of ``model_file``,
    in order; only fixed names in the model's own folder ``F`` (and rl-zoo3's sub-folder):

    1. ``F/PREFIX_vecnormalize_N_steps.pkl`` for a checkpoint ``F/PREFIX_N_steps.zip``
       (SB3's ``CheckpointCallback``),
    2. ``F/vecnormalize.pkl`` (this project's :func:`train`, SB3 examples),
    3. ``F/S/vecnormalize.pkl`` (rl-zoo3: ``logs/<algo>/<ENV_ID>_<n>/<ENV_ID>.zip``,
       ``best_model.zip``, ``rl_model_N_steps.zip`` beside the ``<ENV_ID>/`` folder), where
       S is ``ArmHoldingRod-v0``, the model file's name without ``.zip``, or F's name
       without its ``_<n>``.
    """
    model_file = Path(model_file)
    folder = model_file.parent
    out = []
    ckpt = re.fullmatch(r"(.+)_(\d+)_steps", model_file.stem)
    if ckpt:
        out.append(folder / f"{ckpt[1]}_vecnormalize_{ckpt[2]}_steps.pkl")
    out.append(folder / "vecnormalize.pkl")
    out += [folder / name / "vecnormalize.pkl" for name in _zoo_names(model_file)]
    return out


def _model_in_folder(folder: Path, best: bool) -> Path:
    """The model file of a run folder: this project's ``model.zip`` / ``best_model.zip`` or
    rl-zoo3's ``<ENV_ID>.zip`` / ``best_model.zip``."""
    zoo = [f"{n}.zip" for n in _zoo_names(folder / "model.zip")]
    names = ["best_model.zip", "model.zip", *zoo] if best else \
        ["model.zip", *zoo, "best_model.zip"]
    for name in names:
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(f"no SB3 model in folder {folder} (looked for "
                            f"{', '.join(dict.fromkeys(names))})")


def _read_meta(folder: Path) -> dict[str, Any]:
    """``meta.json`` of a run of :func:`train` (in ``folder``, or its parent for a model in
    ``checkpoints/``); ``{}`` if there is none. JSON only: reading it runs nothing."""
    places = [folder / "meta.json"]
    if folder.name == "checkpoints":
        places.append(folder.parent / "meta.json")
    for place in places:
        if not place.is_file():
            continue
        try:
            meta = json.loads(place.read_text(encoding="utf-8"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise ValueError(f"{place} is not valid JSON ({exc})") from None
        if isinstance(meta, dict) and meta.get("format") == META_FORMAT:
            return meta
    return {}


def _plain_yaml(path: Path) -> Any:
    """A YAML file read with the safe loader, python tags read as plain data (rl-zoo3 writes
    ``config.yml`` / ``args.yml`` as ``OrderedDict``s): nothing is imported or called."""
    import yaml

    class PlainLoader(yaml.SafeLoader):
        """SafeLoader that reads ``!!python/...`` nodes as plain lists, dicts and strings."""

    def construct(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Any:
        if isinstance(node, yaml.SequenceNode):
            items = loader.construct_sequence(node, deep=True)
            if suffix.endswith("OrderedDict") and len(items) == 1 and isinstance(items[0], list) \
                    and all(isinstance(kv, list) and len(kv) == 2 for kv in items[0]):
                return {k: v for k, v in items[0]}
            return items
        if isinstance(node, yaml.MappingNode):
            return loader.construct_mapping(node, deep=True)
        return loader.construct_scalar(node)

    PlainLoader.add_multi_constructor("tag:yaml.org,2002:python/", construct)
    try:
        return yaml.load(path.read_text(encoding="utf-8"), Loader=PlainLoader)  # noqa: S506
    except (yaml.YAMLError, UnicodeDecodeError, TypeError) as exc:
        raise ValueError(f"{path} is not readable YAML ({str(exc).splitlines()[0]})") from None


def _read_zoo(model_file: Path) -> dict[str, Any]:
    """rl-zoo3's ``config.yml`` (hyperparameters) and ``args.yml`` (command line, with
    ``env_kwargs``) beside ``model_file``, as plain data; ``{}`` where absent."""
    out: dict[str, Any] = {}
    for name in _zoo_names(model_file):
        folder = model_file.parent / name
        for key in ("config", "args"):
            if key not in out and (folder / f"{key}.yml").is_file():
                value = _plain_yaml(folder / f"{key}.yml")
                if isinstance(value, dict):
                    out[key] = value
                    out[f"{key}_path"] = folder / f"{key}.yml"
    return out


def _zoo_env_kwargs(zoo: dict[str, Any]) -> dict[str, Any]:
    """The environment keywords of an rl-zoo3 run: ``args.yml``'s ``env_kwargs`` over those of
    the RL-ready id its ``env`` names (``registration.rl_kwargs``: dt, observation, action
    bound), so that a model trained with ``--env ArmRod-ReachPoint-v0`` and no
    ``env_kwargs`` is scored at that id's settings."""
    from arm_env.registration import rl_id_kwargs, rl_id_task

    args = zoo.get("args", {})
    given = args.get("env_kwargs") or {}
    given = given if isinstance(given, dict) else {}
    env = args.get("env")
    base = rl_id_kwargs(env) if isinstance(env, str) and rl_id_task(env) else {}
    return {**base, **given}


def _trained_with_normalization(meta: dict[str, Any], zoo: dict[str, Any]
                                ) -> tuple[bool | None, str]:
    """Whether the run's records say it normalized observations, and where that is said."""
    if "normalize" in meta:
        return bool(meta["normalize"]), f"meta.json: normalize {meta['normalize']}"
    if "config" in zoo:
        norm = zoo["config"].get("normalize", False)
        if isinstance(norm, str):
            obs = not re.search(r"norm_obs['\"]?\s*[:=]\s*False", norm)
        elif isinstance(norm, dict):
            obs = bool(norm.get("norm_obs", True))
        else:
            obs = bool(norm)
        return obs, f"{zoo['config_path']}: normalize {norm!r}"
    return None, ""


def _observation_wrappers(meta: dict[str, Any], zoo: dict[str, Any], folder: Path
                          ) -> list[str]:
    """The observation wrappers the model was trained behind: ``meta.json``'s
    ``observation_wrappers`` (``arm-rod grid``), else those its ``job.json``'s hyperparameters
    (a grid job written before that key) or rl-zoo3's ``config.yml`` name in ``env_wrapper``
    (other wrappers there, e.g. reward shaping, do not change what the policy
    sees); only names of :data:`arm_env.train.wrappers.OBSERVATION_WRAPPERS`."""
    from arm_env.train.wrappers import OBSERVATION_WRAPPERS

    job = folder / "job.json"
    if "observation_wrappers" in meta:
        names = meta["observation_wrappers"]
    else:
        source = zoo.get("config", {})
        if meta and job.is_file():  # a grid job's hyperparameters
            try:
                source = json.loads(job.read_text(encoding="utf-8")).get("hyperparams")
            except (ValueError, UnicodeDecodeError, AttributeError) as exc:
                raise ValueError(f"{job} is not valid JSON ({exc})") from None
            source = source if isinstance(source, dict) else {}
        value = source.get("env_wrapper")
        items = value if isinstance(value, list) else [] if value is None else [value]
        names = [next(iter(i)) if isinstance(i, dict) and len(i) == 1 else i for i in items]
        names = [n for n in names if n in OBSERVATION_WRAPPERS]
    if not isinstance(names, list) or any(n not in OBSERVATION_WRAPPERS for n in names):
        raise ValueError(f"unknown observation wrappers {names!r} in the run's records "
                         f"(known: {', '.join(OBSERVATION_WRAPPERS)})")
    return list(names)


def load_vecnormalize(path: str | Path, observation: str,
                      observation_wrappers: Sequence[str] = ()) -> Any:
    """``VecNormalize`` statistics from ``path`` (SB3's ``VecNormalize.load``), frozen for
    evaluation; ``observation_wrappers``: names of
    :data:`arm_env.train.wrappers.OBSERVATION_WRAPPERS` the model observed through. A pickle:
    it runs code when loaded; call this only on a file you trust."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from arm_env.train.wrappers import OBSERVATION_WRAPPERS

    def make() -> Any:  # only its spaces matter; a wrapper for one task gets that task
        task = next((OBSERVATION_WRAPPERS[n].task for n in observation_wrappers
                     if OBSERVATION_WRAPPERS[n].task), None)
        env = make_env(observation=observation, **({"task": task} if task else {}))
        for name in observation_wrappers:
            env = OBSERVATION_WRAPPERS[name](env)
        return env

    venv = DummyVecEnv([make])
    try:
        vn = VecNormalize.load(str(path), venv)
    except Exception as exc:  # a foreign pickle, other spaces, a truncated file
        venv.close()
        text = str(exc).strip().splitlines()
        raise ValueError(f"cannot load VecNormalize statistics {path}: "
                         f"{text[0] if text else type(exc).__name__}") from None
    vn.training = False
    vn.norm_reward = False
    return vn


# ---------------------------------------------------------------------- policy adapter
class SB3Policy:
    """A saved SB3 model as a policy on the unscaled ArmHoldingRod environment.

    An SB3 model (``.zip``) and a ``VecNormalize`` file (``.pkl``) run code when loaded, as
    any pickle does: give only paths you trust. The model is loaded from ``path``; the
    statistics from ``vecnormalize`` if given, else from the fixed names of
    :func:`vecnormalize_candidates` in the model's own folder, nowhere else.

    Args:
        path: a folder written by :func:`train` (``model.zip`` or ``best_model.zip``,
            ``vecnormalize.pkl``, ``meta.json``), an rl-zoo3 run folder
            (``<ENV_ID>.zip``, ``best_model.zip``, ``<ENV_ID>/vecnormalize.pkl``) or an SB3
            ``.zip`` file. rl-zoo3's ``args.yml`` gives the settings of the RL-ready id its
            ``env`` names (dt, observation, action bound; ``env_kwargs`` over them). Without
            ``meta.json`` or ``args.yml``, the observation mode follows the model's
            observation size (9: state, 17: goal) and actions are mapped from ``[-1, 1]``
            to ``+-action_bound`` (rl-zoo3's ``env_kwargs``, else the environment's default
            1000 N·m/s) only if the model's action space is ``[-1, 1]``.
        best: prefer ``best_model.zip`` over the final model in a folder.
        algo: the algorithm (``"SAC"``, ...); default: ``meta.json``'s, else read from the
            zip's ``data`` entry (:func:`detect_algorithm`).
        vecnormalize: the statistics file; ``None``: look them up; ``False`` or ``"none"``:
            load none (and do not warn). Where none are found and the run's records do not
            say it was trained without them, a :class:`MissingNormalizationWarning` is
            issued.

    Attributes:
        observation: ``"state"`` or ``"goal"``; ``control_dt``: the model's control step [s];
        algo: the algorithm's class name; model_path, vecnormalize_path: the files loaded.
    """

    def __init__(self, path: str | Path, best: bool = False, algo: str | None = None,
                 vecnormalize: str | Path | bool | None = None) -> None:
        limit_threads(1)
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"SB3 model {path} not found")
        if path.is_dir():
            recover_dir(path)
            path = _model_in_folder(path, best)
        self.model_path = path
        self.meta = _read_meta(path.parent)
        zoo = _read_zoo(path)
        data = read_sb3_data(path)
        cls = algorithm_class(algo or self.meta.get("algo") or detect_algorithm(data, path))
        self.algo = cls.__name__
        _check_spaces(data, path)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # SB3's notes on versions and Box bounds
                self.model = cls.load(path, device="cpu")
        except Exception as exc:  # a zip of another algorithm, truncated entries
            text = str(exc).strip().splitlines()
            raise ValueError(f"cannot load SB3 model {path} as {self.algo}: "
                             f"{text[0] if text else type(exc).__name__}") from None
        env_kwargs = self.meta.get("env_kwargs") or _zoo_env_kwargs(zoo)
        space = self.model.action_space
        obs_dim = int(self.model.observation_space.shape[0])
        self.observation = self.meta.get("observation") or env_kwargs.get(
            "observation", "state" if obs_dim == 9 else "goal")
        self.observation_wrappers = _observation_wrappers(self.meta, zoo, path.parent)
        from arm_env.train.wrappers import OBSERVATION_WRAPPERS

        # what the observation wrappers append, computed here as in training
        self._features = [OBSERVATION_WRAPPERS[n].features for n in self.observation_wrappers]
        self.params = None  # the environment's ArmParams, which the features read
        if self.observation_wrappers:
            self.params = make_env(**env_kwargs).unwrapped.params
        expected = {"state": 9, "goal": OBS_DIM}.get(self.observation, -1) + sum(
            OBSERVATION_WRAPPERS[n].n_features for n in self.observation_wrappers)
        if obs_dim != expected:
            raise ValueError(f"SB3 model {path} observes {obs_dim} values, but its records "
                             f"say observation={self.observation!r} with the observation "
                             f"wrappers {self.observation_wrappers or 'none'} ({expected})")
        dt = self.meta.get("control_dt", env_kwargs.get("dt"))
        self.control_dt = float(dt) if isinstance(dt, (int, float)) and dt > 0 else None
        unit = bool(np.allclose(space.low, -1) and np.allclose(space.high, 1))
        self.rescaled = self.meta.get("action_rescaled", unit)
        # a [-1, 1] model acted through a rescaling wrapper on +-action_bound
        bound = float(env_kwargs.get("action_bound", 1000.0))
        self.action_low = np.asarray(self.meta.get("action_low", -bound if unit else space.low),
                                     dtype=np.float64)
        self.action_high = np.asarray(self.meta.get("action_high", bound if unit else
                                                    space.high), dtype=np.float64)

        self.vecnormalize = None
        self.vecnormalize_path: Path | None = None
        off = vecnormalize is False or (isinstance(vecnormalize, str)
                                        and vecnormalize.lower() == "none")
        if off:
            stats = None
        elif vecnormalize is not None and vecnormalize is not True:
            stats = require_file(vecnormalize, "VecNormalize statistics")
        else:
            stats = next((p for p in vecnormalize_candidates(path) if p.is_file()), None)
        if stats is not None:
            self.vecnormalize = load_vecnormalize(stats, self.observation,
                                                  self.observation_wrappers)
            self.vecnormalize_path = stats
        elif not off:
            trained, why = _trained_with_normalization(self.meta, zoo)
            if trained is not False:
                looked = ", ".join(str(p) for p in vecnormalize_candidates(path))
                said = (f"it was trained with them ({why}), so its scores will be wrong"
                        if trained else "if it was trained with them, its scores will be wrong")
                warnings.warn(f"no VecNormalize statistics for SB3 model {path} (looked for "
                              f"{looked}); {said}. Name the file (leaderboard: --vecnormalize "
                              f"NAME=PATH), or say there are none (--vecnormalize NAME=none)",
                              MissingNormalizationWarning, stacklevel=2)

    @property
    def description(self) -> str:
        """What was loaded, for reports."""
        stats = f"VecNormalize {repo_path(self.vecnormalize_path)}" \
            if self.vecnormalize_path else "no VecNormalize"
        return f"SB3 {self.algo} model {repo_path(self.model_path)} ({stats})"

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions [N·m/s] for raw observations (single or batched)."""
        obs = np.asarray(observation, dtype=np.float64)
        for features in self._features:  # the observation wrappers, as in training
            obs = np.concatenate((obs, features(obs, self.params)), axis=-1)
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs)
        act, state = self.model.predict(obs.astype(np.float32), state=state,
                                        episode_start=episode_start,
                                        deterministic=deterministic)
        act = np.asarray(act, dtype=np.float64)
        if self.rescaled:
            act = self.action_low + (np.clip(act, -1, 1) + 1.0) * 0.5 * (
                self.action_high - self.action_low)
        return act, state


# ---------------------------------------------------------------------- command line
def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the PPO options to ``parser``."""
    from arm_env.tasks import TASK_NAMES

    parser.add_argument("--task", default="reach_point", choices=list(TASK_NAMES))
    parser.add_argument("--out", default=None,
                        help="output folder (default results/ppo/TASK); replaced whole by a "
                             "finished run, so it must be new, empty or an earlier PPO run")
    parser.add_argument("--timesteps", type=int_arg(1), default=None, metavar="N",
                        help="override n_timesteps (>= 1)")
    parser.add_argument("--seed", type=int_arg(0), default=0)
    parser.add_argument("--config", default=str(CONFIG_PATH), metavar="YAML",
                        help="hyperparameter YAML (default train/ppo.yaml)")
    parser.add_argument("--quick", action="store_true",
                        help="seconds-long smoke run (the config's quick entry; --timesteps "
                             "still wins)")
    parser.add_argument("--no-progress", action="store_true")
    return parser


def run_from_args(args: argparse.Namespace) -> int:
    """Train from parsed arguments and print a summary."""
    try:
        summary = train(args.task, args.out or f"results/ppo/{args.task}", quick=args.quick,
                        timesteps=args.timesteps, seed=args.seed,
                        progress=not args.no_progress, config_path=args.config)
    except (ValueError, FileNotFoundError, IsADirectoryError, NotADirectoryError) as exc:
        print(f"arm-rod ppo: error: {exc}", file=sys.stderr)
        return 2
    print(f"saved {summary['out']}: {summary['timesteps']} timesteps in "
          f"{summary['wall_s']:.1f} s ({summary['timesteps_per_s']:.0f} timesteps/s), final "
          f"evaluation return {summary['final_eval_return']}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m arm_env.train.ppo [options]``."""
    return script_main("arm-rod ppo", __doc__, add_arguments, run_from_args, argv)


if __name__ == "__main__":
    raise SystemExit(main())
