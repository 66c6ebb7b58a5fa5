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
   ``checkpoints/``, ``curve.json`` and ``curve.png`` (training and evaluation returns).

:class:`SB3Policy` loads such a folder (or any SB3 ``.zip``) as a policy on the *unscaled*
environment: it normalizes observations, maps actions back to N·m/s and, through
``control_dt``, tells an evaluator to hold each action ``control_dt / dt`` fine steps.
torch uses 1 thread (NOTES.md).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from arm_env.train.common import (
    ENV_ID,
    atomic_write,
    limit_threads,
    save_figure,
    script_main,
    write_json,
)

CONFIG_PATH = Path(__file__).with_name("ppo.yaml")
NON_PPO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "env_kwargs", "eval_freq",
                "n_eval_episodes", "checkpoint_freq")


def load_hyperparams(task: str, quick: bool = False,
                     path: str | Path = CONFIG_PATH) -> dict[str, Any]:
    """Hyperparameters of ``task`` from ``ppo.yaml`` (``quick`` overlays the quick entry)."""
    import yaml

    with open(path, encoding="utf-8") as f:
        table = yaml.safe_load(f)
    if task not in table or task in ("default", "quick"):
        names = [k for k in table if k not in ("default", "quick")]
        raise ValueError(f"no PPO hyperparameters for task {task!r} in {path}; have {names}")
    hp = dict(table[task])
    if quick:
        hp.update(table.get("quick", {}))
    return hp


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
        kwargs["activation_fn"] = acts[kwargs["activation_fn"].lower()]
    return kwargs


def train(task: str = "reach_point", out: str | Path = "results/ppo/reach_point",
          quick: bool = False, timesteps: int | None = None, seed: int = 0,
          progress: bool = True, config_path: str | Path = CONFIG_PATH) -> dict[str, Any]:
    """Train PPO on ``task``; write the model, normalization, checkpoints and curve to ``out``.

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
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from arm_env.tasks import TASK_NAMES

    if task not in TASK_NAMES:
        raise ValueError(f"unknown task {task!r}; choose one of {list(TASK_NAMES)}")
    hp = load_hyperparams(task, quick, config_path)
    n_timesteps = int(timesteps if timesteps is not None else hp["n_timesteps"])
    if n_timesteps < 1:
        raise ValueError(f"timesteps must be >= 1, got {n_timesteps}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(hp["env_kwargs"])
    n_envs = int(hp["n_envs"])

    def vec(n: int, seed_: int) -> Any:
        return make_vec_env(make_train_env, n_envs=n, seed=seed_,
                            env_kwargs={"env_kwargs": env_kwargs, "task": task},
                            vec_env_cls=DummyVecEnv)

    norm = hp.get("normalize") or None
    venv = vec(n_envs, seed)
    eval_env = vec(1, seed + 10_000)
    if norm:
        venv = VecNormalize(venv, gamma=hp.get("gamma", 0.99), **norm)
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                **{k: v for k, v in norm.items() if k != "norm_reward"})
    ppo_kwargs = {k: v for k, v in hp.items() if k not in NON_PPO_KEYS}
    ppo_kwargs["policy_kwargs"] = _policy_kwargs(ppo_kwargs.get("policy_kwargs"))
    model = PPO(hp.get("policy", "MlpPolicy"), venv, seed=seed, verbose=0, device="cpu",
                **ppo_kwargs)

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

    per_env = lambda freq: max(1, int(freq) // n_envs)  # noqa: E731
    eval_cb = EvalCallback(eval_env, n_eval_episodes=int(hp["n_eval_episodes"]),
                           eval_freq=per_env(hp["eval_freq"]), deterministic=True,
                           best_model_save_path=str(out), log_path=str(out / "eval"),
                           verbose=0)
    ckpt_cb = CheckpointCallback(save_freq=per_env(hp["checkpoint_freq"]),
                                 save_path=str(out / "checkpoints"), name_prefix="ppo",
                                 save_vecnormalize=bool(norm))
    t0 = time.perf_counter()
    model.learn(total_timesteps=n_timesteps, callback=CallbackList([ReturnLogger(), eval_cb,
                                                                    ckpt_cb]),
                progress_bar=progress)
    wall = time.perf_counter() - t0
    if eval_cb.evaluations_timesteps:
        curve["eval_timesteps"] = [float(t) for t in eval_cb.evaluations_timesteps]
        curve["eval_return"] = [float(np.mean(r)) for r in eval_cb.evaluations_results]

    atomic_write(out / "model.zip", lambda p: model.save(p))
    if norm:
        atomic_write(out / "vecnormalize.pkl", lambda p: venv.save(p))
    low, high = -float(env_kwargs.get("action_bound", 1000.0)), float(
        env_kwargs.get("action_bound", 1000.0))
    meta = {
        "format": "arm-rod-sb3-v1", "algo": "PPO", "env_id": ENV_ID, "task": task,
        "env_kwargs": env_kwargs, "observation": env_kwargs.get("observation", "state"),
        "control_dt": float(env_kwargs.get("dt", 1e-3)), "action_low": low,
        "action_high": high, "action_rescaled": True, "normalize": bool(norm),
        "timesteps": int(model.num_timesteps), "wall_s": wall,
        "timesteps_per_s": model.num_timesteps / wall, "seed": seed, "quick": quick,
        "hyperparams": {k: v for k, v in hp.items() if k != "policy_kwargs"},
    }
    write_json(out / "meta.json", meta)
    write_json(out / "curve.json", curve)
    plot_curve(curve, out / "curve.png", title=f"PPO on {ENV_ID} ({task})")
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


# ---------------------------------------------------------------------- policy adapter
class SB3Policy:
    """A saved SB3 model as a policy on the unscaled ArmHoldingRod environment.

    Args:
        path: a folder written by :func:`train` (``model.zip`` or ``best_model.zip``,
            ``vecnormalize.pkl``, ``meta.json``) or an SB3 ``.zip`` file. Without
            ``meta.json``, PPO is assumed, the observation mode follows the model's observation
            size (9: state, 17: goal) and actions are mapped from ``[-1, 1]`` to the
            environment's bounds only if the model's action space is ``[-1, 1]``.
        best: prefer ``best_model.zip`` over ``model.zip`` in a folder.

    Attributes:
        observation: ``"state"`` or ``"goal"``; ``control_dt``: the model's control step [s].
    """

    def __init__(self, path: str | Path, best: bool = False) -> None:
        limit_threads(1)
        import stable_baselines3 as sb3

        path = Path(path)
        folder = path if path.is_dir() else path.parent
        meta_path = folder / "meta.json"
        self.meta: dict[str, Any] = json.loads(meta_path.read_text()) if meta_path.exists() \
            else {}
        if path.is_dir():
            name = "best_model.zip" if best and (path / "best_model.zip").exists() \
                else "model.zip"
            path = path / name
        algo = getattr(sb3, self.meta.get("algo", "PPO"))
        self.model = algo.load(path, device="cpu")
        self.obs_rms = None
        vn = folder / "vecnormalize.pkl"
        if vn.exists():
            with open(vn, "rb") as f:
                self.vecnormalize = pickle.load(f)
        else:
            self.vecnormalize = None
        space = self.model.action_space
        obs_dim = self.model.observation_space.shape[0]
        self.observation = self.meta.get("observation", "state" if obs_dim == 9 else "goal")
        self.control_dt = self.meta.get("control_dt")
        unit = bool(np.allclose(space.low, -1) and np.allclose(space.high, 1))
        self.rescaled = self.meta.get("action_rescaled", unit)
        self.action_low = np.asarray(self.meta.get("action_low", space.low), dtype=np.float64)
        self.action_high = np.asarray(self.meta.get("action_high", space.high),
                                      dtype=np.float64)

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions [N·m/s] for raw observations (single or batched)."""
        obs = np.asarray(observation, dtype=np.float64)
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
    parser.add_argument("--task", default="reach_point")
    parser.add_argument("--out", default=None, help="output folder (default results/ppo/TASK)")
    parser.add_argument("--timesteps", type=int, default=None, help="override n_timesteps")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", default=str(CONFIG_PATH), help="hyperparameter YAML")
    parser.add_argument("--quick", action="store_true", help="seconds-long smoke run")
    parser.add_argument("--no-progress", action="store_true")
    parser.set_defaults(func=run_from_args)
    return parser


def run_from_args(args: argparse.Namespace) -> int:
    """Train from parsed arguments and print a summary."""
    try:
        summary = train(args.task, args.out or f"results/ppo/{args.task}", quick=args.quick,
                        timesteps=args.timesteps, seed=args.seed,
                        progress=not args.no_progress, config_path=args.config)
    except ValueError as exc:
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
