"""rl-zoo3-format hyperparameters (``train/hyperparams/<algo>.yml``) read safely, and the SB3
model they describe, built the way rl-zoo3 builds it.

The files are rl-zoo3's own format, keyed by env id, so that
``python -m rl_zoo3.train --algo ALGO --env ID --gym-packages arm_env -conf FILE`` loads them
unchanged. rl-zoo3 ``eval``s some string values (``policy_kwargs``, ``normalize``); this reader
does not: it uses ``yaml.safe_load`` and takes mappings (or a literal string for
``normalize``, read by :func:`ast.literal_eval`) only, refusing anything it would have to run.

What rl-zoo3 does with the keys that are not algorithm arguments, and so what
:func:`build_model` does too:

* ``n_envs`` copies in a ``DummyVecEnv`` (``make_vec_env(env_id, n_envs, seed=seed)``, each
  with a ``Monitor``);
* ``normalize``: ``VecNormalize(venv, **normalize, gamma=gamma)`` (rl-zoo3 passes the
  algorithm's ``gamma``);
* ``noise_type`` / ``noise_std``: a ``NormalActionNoise`` (or Ornstein-Uhlenbeck) of that std;
* ``n_timesteps``: the budget; ``policy``: the policy name;
* a list ``train_freq`` becomes a tuple; numbers for ``learning_rate`` / ``clip_range`` are
  constants (rl-zoo3's ``lin_<x>`` linear schedules are read too);
* ``env_wrapper``: each training environment wrapped (inside its ``Monitor``, as rl-zoo3
  does), but only by a wrapper of :data:`arm_env.train.wrappers.ENV_WRAPPERS`, named as
  rl-zoo3 names it (``arm_env.train.wrappers.TerminalCostShaping``, a string, a list of
  them, or ``{name: {}}``): rl-zoo3 imports whatever the file names, this reader imports
  nothing. The observation wrappers among them (``KinematicObservation``) are applied to
  every evaluation environment of the model too (:func:`wrap_for_evaluation`).
"""

from __future__ import annotations

import ast
import copy
import math
from pathlib import Path
from typing import Any

HYPERPARAMS_DIR = Path(__file__).with_name("hyperparams")
ALGOS = ("ppo", "sac", "td3", "tqc")
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "normalize", "noise_type", "noise_std",
            "env_kwargs", "env_wrapper")
"""rl-zoo3 keys that are not algorithm arguments (handled by :func:`build_model`)."""
_UNSUPPORTED = ("vec_env_wrapper", "frame_stack", "callback", "monitor_kwargs",
                "replay_buffer_class", "replay_buffer_kwargs")


def algorithm(algo: str) -> type:
    """The SB3 / sb3-contrib class of ``algo`` (one of :data:`ALGOS`)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGOS)}")
    if algo == "tqc":
        try:
            from sb3_contrib import TQC
        except ImportError:
            raise ValueError("TQC needs sb3-contrib (pip install sb3-contrib)") from None
        return TQC
    import stable_baselines3 as sb3

    return getattr(sb3, algo.upper())


def load_hyperparams(algo: str, env_id: str, path: str | Path | None = None) -> dict[str, Any]:
    """The entry ``env_id`` of ``hyperparams/<algo>.yml`` (or ``path``), checked.

    Raises:
        FileNotFoundError: the file does not exist.
        ValueError: not YAML, no entry for ``env_id``, or a value this reader will not take
            (the message names the file, the id and the key).
    """
    import yaml

    algorithm(algo)
    path = Path(path) if path is not None else HYPERPARAMS_DIR / f"{algo}.yml"
    if not path.is_file():
        raise FileNotFoundError(f"hyperparameter file {path} not found")
    try:
        table = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not readable YAML ({str(exc).splitlines()[0]})") from None
    if not isinstance(table, dict) or env_id not in table:
        have = sorted(table) if isinstance(table, dict) else []
        raise ValueError(f"{path} has no entry for {env_id!r} (has {have})")
    hp = table[env_id]
    if not isinstance(hp, dict):
        raise ValueError(f"{path}: the entry {env_id!r} is not a mapping")
    hp = dict(hp)
    where = f"{path} ({env_id})"
    for key in _UNSUPPORTED:
        if key in hp:
            raise ValueError(f"{where}: {key!r} is not supported by arm-rod grid")
    _check(hp, where)
    return hp


def _check(hp: dict[str, Any], where: str) -> None:
    """The rl-zoo3 keys have values :func:`build_model` can use."""
    n = hp.get("n_timesteps")
    if isinstance(n, bool) or not isinstance(n, (int, float)) or not math.isfinite(n) or n < 1:
        raise ValueError(f"{where}: n_timesteps must be a number >= 1, got {n!r}")
    n_envs = hp.get("n_envs", 1)
    if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
        raise ValueError(f"{where}: n_envs must be an integer >= 1, got {n_envs!r}")
    if "policy_kwargs" in hp and not isinstance(hp["policy_kwargs"], dict):
        raise ValueError(f"{where}: write policy_kwargs as a YAML mapping (a string would "
                         f"have to be evaluated as Python)")
    normalize_kwargs(hp.get("normalize", False), where)
    if hp.get("noise_type") is not None:
        std = hp.get("noise_std")
        if hp["noise_type"] not in ("normal", "ornstein-uhlenbeck"):
            raise ValueError(f"{where}: noise_type must be 'normal' or 'ornstein-uhlenbeck'")
        if isinstance(std, bool) or not isinstance(std, (int, float)) or not std > 0:
            raise ValueError(f"{where}: noise_std must be a number > 0, got {std!r}")
    if "env_kwargs" in hp and not isinstance(hp["env_kwargs"], dict):
        raise ValueError(f"{where}: env_kwargs must be a mapping")
    env_wrappers(hp.get("env_wrapper"), where)


def env_wrappers(value: Any, where: str = "env_wrapper") -> list[type]:
    """The wrapper classes of an rl-zoo3 ``env_wrapper`` value (``None``: none), looked up in
    :data:`arm_env.train.wrappers.ENV_WRAPPERS`; anything else is refused by name."""
    from arm_env.train.wrappers import ENV_WRAPPERS

    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    out = []
    for item in items:
        if isinstance(item, dict) and len(item) == 1:
            (name, kwargs), = item.items()
            if kwargs not in (None, {}):
                raise ValueError(f"{where}: env_wrapper {name!r} takes no arguments, got "
                                 f"{kwargs!r}")
        else:
            name = item
        if not isinstance(name, str) or name not in ENV_WRAPPERS:
            raise ValueError(f"{where}: env_wrapper {name!r} is not supported (choose from "
                             f"{', '.join(ENV_WRAPPERS)})")
        out.append(ENV_WRAPPERS[name])
    return out


def observation_wrappers(value: Any) -> list[type]:
    """Those of :func:`env_wrappers` that change the observation
    (:data:`arm_env.train.wrappers.OBSERVATION_WRAPPERS`), in their order: what an evaluation
    of the model must apply too."""
    from arm_env.train.wrappers import OBSERVATION_WRAPPERS

    return [c for c in env_wrappers(value) if c in OBSERVATION_WRAPPERS.values()]


def observation_wrapper_names(value: Any) -> list[str]:
    """The names (as :data:`arm_env.train.wrappers.OBSERVATION_WRAPPERS` keys them) of the
    observation wrappers of an ``env_wrapper`` value, in order."""
    from arm_env.train.wrappers import OBSERVATION_WRAPPERS

    names = {cls: name for name, cls in OBSERVATION_WRAPPERS.items()}
    return [names[c] for c in observation_wrappers(value)]


def wrap_for_evaluation(env: Any, hp: dict[str, Any]) -> Any:
    """``env`` wrapped in the observation wrappers of ``hp["env_wrapper"]`` (none: ``env``)."""
    for cls in observation_wrappers(hp.get("env_wrapper")):
        env = cls(env)
    return env


def _wrapper_class(classes: list[type]) -> Any:
    """``make_vec_env``'s ``wrapper_class`` applying ``classes`` in order (None if none)."""
    if not classes:
        return None

    def wrap(env: Any) -> Any:
        for cls in classes:
            env = cls(env)
        return env

    return wrap


def normalize_kwargs(value: Any, where: str = "normalize") -> dict[str, Any] | None:
    """``VecNormalize`` keywords of an rl-zoo3 ``normalize`` value (``None``: no
    normalization). A string is read as a Python literal (``"{'norm_obs': True}"``), never
    evaluated; ``dict(...)`` strings are refused."""
    if value is None or value is False:
        return None
    if value is True:
        return {}
    if isinstance(value, str):
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise ValueError(f"{where}: normalize {value!r} is not a literal mapping (write "
                             f"it as a YAML mapping)") from None
    if not isinstance(value, dict):
        raise ValueError(f"{where}: normalize must be true, false or a mapping, got {value!r}")
    return dict(value)


def _schedule(value: Any) -> Any:
    """rl-zoo3's ``lin_<x>`` (linear from x to 0) or a constant.

    The linear schedule stops at 0. SB3 passes ``1 - num_timesteps / total_timesteps``, and
    an on-policy run collects whole rollouts of ``n_envs x n_steps``, so when the budget is
    not a multiple of that the last rollout overshoots it and the progress is negative;
    rl-zoo3's own ``SimpleLinearSchedule`` then returns a negative learning rate, which SB3
    writes into the optimizer unchecked: the last update ascends the loss (what it cost:
    docs/rl_baselines.md#the-last-update)."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress: max(progress, 0.0) * start
    return value


def build_venv(env_id: str, hp: dict[str, Any], seed: int, stats: Path | None = None) -> Any:
    """The training ``VecEnv`` of ``hp`` as rl-zoo3 builds it: ``n_envs`` seeded copies in a
    ``DummyVecEnv``, wrapped in ``VecNormalize`` if ``normalize`` is set (fresh, or with the
    statistics saved at ``stats``, SB3's own file format; ``stats`` is ignored without
    ``normalize``)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import arm_env  # noqa: F401  (registers the ids)

    venv = make_vec_env(env_id, n_envs=int(hp.get("n_envs", 1)), seed=seed,
                        env_kwargs=hp.get("env_kwargs") or None, vec_env_cls=DummyVecEnv,
                        wrapper_class=_wrapper_class(env_wrappers(hp.get("env_wrapper"))))
    norm = normalize_kwargs(hp.get("normalize", False))
    if norm is None:
        return venv
    if stats is not None:
        venv = VecNormalize.load(str(stats), venv)
        venv.training = True
        return venv
    if "gamma" in hp:
        norm["gamma"] = hp["gamma"]
    return VecNormalize(venv, **norm)


def build_model(algo: str, env_id: str, hp: dict[str, Any], seed: int,
                overrides: dict[str, Any] | None = None) -> tuple[Any, Any]:
    """The SB3 model and its training ``VecEnv`` for ``hp`` (an entry of the hyperparameter
    file), as rl-zoo3 builds them; ``overrides`` replaces entries first (``--quick``).

    Returns:
        (model, venv): ``venv`` is the ``VecNormalize`` wrapper if ``normalize`` is set.
    """
    import numpy as np
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    import arm_env  # noqa: F401  (registers the ids)

    hp = {**hp, **(overrides or {})}
    cls = algorithm(algo)
    # a copy: SB3's off-policy algorithms write use_sde into the policy_kwargs they are given,
    # which would change the job's settings (and its key) after the fact
    kwargs = copy.deepcopy({k: v for k, v in hp.items() if k not in ZOO_KEYS})
    venv = build_venv(env_id, hp, seed)
    if hp.get("noise_type") is not None:
        n = venv.action_space.shape[0]
        noise_cls = NormalActionNoise if hp["noise_type"] == "normal" else \
            OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = noise_cls(mean=np.zeros(n),
                                           sigma=float(hp["noise_std"]) * np.ones(n))
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    for key in ("learning_rate", "clip_range"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key])
    try:
        model = cls(hp.get("policy", "MlpPolicy"), venv, seed=seed, verbose=0, device="cpu",
                    **kwargs)
    except (TypeError, ValueError) as exc:
        venv.close()
        raise ValueError(f"{algo} on {env_id}: {str(exc).splitlines()[0]}") from None
    return model, venv
