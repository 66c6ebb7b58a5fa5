r"""Wrappers for the robustness track and for coarse-step RL.

Both perturbation wrappers act through the torque ``tau`` (state entries 6-8): the action
(torque rate ``u``) is changed so that, after the environment's Euler step (3.4)
``tau^{k+1} = tau^k + dt u^k``, the torque carries the perturbation, and the reward is
corrected so that the policy is charged the effort ``w2 |u|^2 dt`` of the command it *gave*,
not of the perturbation. Only the public interface is used: the torque is read from the
observation (entries 6-8 in both ``"state"`` and ``"goal"`` observations), ``w2`` from the
task and ``dt`` from the environment.

* :class:`MotorNoise` -- signal-dependent motor noise (Harris & Wolpert 1998: the noise's
  standard deviation grows in proportion to the motor command). The torque follows the
  stochastic differential equation ``d tau = u dt + sigma |tau| dW`` (component-wise,
  ``W`` a standard Wiener process), discretized as
  ``tau^{k+1} = tau^k + dt u^k + sigma |tau^k + dt u^k| sqrt(dt) xi^k``, ``xi ~ N(0, I)``.
  The ``sqrt(dt)`` makes the noise's effect independent of the control step.
* :class:`TorqueDisturbance` -- an external torque pulse: ``d`` [N·m] is added to the torques
  from ``start`` to ``start + duration`` seconds into the movement (then removed again).
* :class:`ActionRepeat` -- hold each action for ``k`` environment steps (rewards summed), so
  an agent can act every ``k dt`` on the fine-step environment and its return stays the
  exact ``-J`` (3.5) at the fine ``dt``.
* :class:`TerminalCostShaping` -- a *training* wrapper for RL: potential-based reward shaping
  (Ng, Harada and Russell 1999) with the potential ``Phi(x) = -w_final q_final(x)``, the
  task's own terminal cost at the current state. Undiscounted, the shaped return of every
  episode is ``-J + w_final q_final(x^1)``: ``-J`` plus a constant of the instance, so the
  optimal policies are the same; the terminal cost, which the reward pays all at the last
  step, is paid instead as the progress of each step. Evaluation stays on the unshaped
  environment (docs/rl_baselines.md).
* :class:`KinematicObservation` -- an *observation* wrapper for RL: the goal observation
  with the 17 task-space features of the imitation learners appended
  (:func:`arm_env.train.features.kinematic_features`: gripper position and velocity (2.1),
  target and velocity errors, obstacle offset and clearance), so that the policy sees where
  the gripper is relative to the target instead of learning the forward kinematics first.
  A model trained with it is evaluated with it (the grid from the job's hyperparameters,
  ``SB3Policy`` from the run's records).
* :class:`TargetStateObservation` -- the same for ``reach_state``, whose goal is a joint-space
  state: the kinematic features against the target state's gripper point and velocity, and
  the joint-space errors to the target state.
* :class:`TerminalObservation` -- :class:`KinematicObservation`'s 34 values followed by the
  14 ``"terminal"`` features of the imitation learners
  (:func:`arm_env.train.features.terminal_features`: the time-to-go pair and the gripper's
  predicted miss at the horizon's end with the joint rates held, as it is and over ``T``,
  ``T^2``); for the point-goal tasks (``reach_state`` is refused).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from arm_env.train.common import env_dt, env_task
from arm_env.train.features import (
    N_FEATURES,
    N_TARGET_STATE_FEATURES,
    N_TERMINAL_FEATURES,
    OBS_DIM,
    kinematic_features,
    target_state_features,
    terminal_features,
)

TORQUE = slice(6, 9)


class _TorquePerturbation(gym.Wrapper):
    """Base class: adds ``delta(obs, u)`` [N·m] to the next torque; corrects the reward."""

    def __init__(self, env: gym.Env, seed_offset: int) -> None:
        super().__init__(env)
        self._seed_offset = seed_offset
        self._rng = np.random.default_rng(seed_offset)
        self._obs: np.ndarray | None = None
        self._k = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([int(seed), self._seed_offset])
        self._obs = np.asarray(obs, dtype=np.float64)
        self._k = 0
        return obs, info

    def delta(self, torque: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Perturbation of the torque at this step [N·m]."""
        raise NotImplementedError

    def step(self, action: Any):
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        dt = env_dt(self.env)
        u = np.asarray(action, dtype=np.float64)
        d = self.delta(self._obs[TORQUE], u, dt)
        u_applied = u + d / dt
        obs, reward, terminated, truncated, info = self.env.step(
            u_applied.astype(np.asarray(action).dtype))
        w2 = env_task(self.env).w2
        reward = float(reward) + w2 * float(u_applied @ u_applied - u @ u) * dt
        self._obs = np.asarray(obs, dtype=np.float64)
        self._k += 1
        info = dict(info)
        info["torque_perturbation"] = d
        return obs, reward, terminated, truncated, info


class MotorNoise(_TorquePerturbation):
    """Signal-dependent motor noise ``d tau = u dt + sigma |tau| dW`` (Harris & Wolpert 1998).

    Args:
        env: an ArmHoldingRod environment.
        sigma: noise intensity [1/sqrt(s)]: after one second at a constant torque, the
            torque's standard deviation is about ``sigma |tau|``.
    """

    def __init__(self, env: gym.Env, sigma: float = 0.2) -> None:
        if not sigma >= 0:
            raise ValueError(f"sigma must be >= 0, got {sigma}")
        super().__init__(env, seed_offset=0x5EED)
        self.sigma = float(sigma)

    def delta(self, torque: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        nominal = torque + dt * u
        return self.sigma * np.abs(nominal) * np.sqrt(dt) * self._rng.standard_normal(3)


class TorqueDisturbance(_TorquePerturbation):
    """An external torque pulse ``torque`` [N·m] during ``[start, start + duration)`` [s].

    Args:
        env: an ArmHoldingRod environment.
        torque: the pulse on the three joints [N·m].
        start, duration: timing of the pulse [s] from the movement's start.
    """

    def __init__(self, env: gym.Env, torque: tuple[float, float, float] = (5.0, 3.0, 1.0),
                 start: float = 0.3, duration: float = 0.1) -> None:
        super().__init__(env, seed_offset=0xD157)
        self.torque = np.asarray(torque, dtype=np.float64)
        if self.torque.shape != (3,):
            raise ValueError(f"torque needs 3 values, got {torque}")
        self.start, self.duration = float(start), float(duration)

    def delta(self, torque: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        k_on = round(self.start / dt)
        k_off = round((self.start + self.duration) / dt)
        if self._k == k_on - 1:
            return self.torque.copy()
        if self._k == k_off - 1:
            return -self.torque
        return np.zeros(3)


class ActionRepeat(gym.Wrapper):
    """Hold each action for ``repeat`` steps of the wrapped environment; sum the rewards."""

    def __init__(self, env: gym.Env, repeat: int) -> None:
        if int(repeat) < 1:
            raise ValueError(f"repeat must be >= 1, got {repeat}")
        super().__init__(env)
        self.repeat = int(repeat)

    def step(self, action: Any):
        total = 0.0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
        return obs, total, terminated, truncated, info


class TerminalCostShaping(gym.Wrapper):
    """Potential-based shaping with ``Phi(x) = -task.terminal_cost(x)`` (module docstring).

    Each step's reward becomes ``r + Phi(x^{k+1}) - Phi(x^k)`` while the episode runs and
    ``r - Phi(x^k)`` on its last step (the terminal state's potential is 0), so the rewards
    of an episode sum to the unshaped return plus ``-Phi(x^1)``, whatever the actions: the
    same optimal policies for the undiscounted cost (3.5). On a diverging episode the last
    step's ``x^k`` is the environment's last finite state, as its reward uses.
    ``info["unshaped_reward"]`` keeps the environment's reward. The terminal cost is the
    task's own (:meth:`arm_env.tasks.Task.terminal_cost`), evaluated on
    ``env.unwrapped.state``; nothing else is read.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self._phi: float | None = None

    def _potential(self) -> float:
        base = self.env.unwrapped
        return -float(env_task(self.env).terminal_cost(base.params, base.state))

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._phi = self._potential()
        return obs, info

    def step(self, action: Any):
        if self._phi is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "unshaped_reward": float(reward)}
        if terminated or truncated:
            shaped = float(reward) - self._phi
            self._phi = None
        else:
            phi = self._potential()
            shaped = float(reward) + phi - self._phi
            self._phi = phi
        return obs, shaped, terminated, truncated, info


class KinematicObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """The goal observation (17 values) followed by its 17 kinematic features (module
    docstring): 34 values, float64. The segment lengths are the environment's own
    (``env.unwrapped.params``); a ``"state"`` observation is refused. The features' bounds
    follow from the observation's: ``|sin|, |cos| <= 1``, every other feature at most
    ``3 G (1 + L)`` in size (``G`` the largest observation bound, ``L`` the arm's length)."""

    n_features = N_FEATURES
    """How many values the wrapper appends to the goal observation."""
    task: str | None = None
    """The only task whose goal the features describe (``None``: every task)."""

    @staticmethod
    def features(obs: np.ndarray, params: Any) -> np.ndarray:
        """The appended values of goal observations ``(..., 17)`` of an environment with
        :class:`arm_env.params.ArmParams` ``params``: what ``SB3Policy`` computes for a model
        trained behind the wrapper."""
        return kinematic_features(obs, np.asarray(params.lengths, dtype=np.float64))

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        space = env.observation_space
        name = type(self).__name__
        if not isinstance(space, gym.spaces.Box) or space.shape != (OBS_DIM,):
            raise ValueError(f"{name} needs the goal observation ({OBS_DIM} "
                             f"values, observation='goal'), got {space}")
        self._params = env.unwrapped.params
        self._check_task()
        big = 3.0 * float(np.max(np.abs([space.low, space.high]))) * (
            1.0 + float(np.sum(self._params.lengths)))
        bound = np.concatenate((np.ones(6), np.full(self.n_features - 6, big)))
        self.observation_space = gym.spaces.Box(np.concatenate((space.low, -bound)),
                                                np.concatenate((space.high, bound)),
                                                dtype=np.float64)

    def _check_task(self) -> None:
        """Refuse a task whose goal the features do not describe (:attr:`task`)."""
        if self.task is None:
            return
        name = env_task(self.env).name
        if name != self.task:
            raise ValueError(f"{type(self).__name__} reads a {self.task} goal, got a {name!r} "
                             f"task; use KinematicObservation")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._check_task()  # options may have changed the task
        return self.observation(obs), info

    def observation(self, observation: Any) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float64)
        return np.concatenate((obs, self.features(obs, self._params)))


class TargetStateObservation(KinematicObservation):
    """For ``reach_state`` (``ArmRod-ReachState-v0``): the goal observation followed by the 23
    :func:`arm_env.train.features.target_state_features`: the kinematic features measured
    against the target state's gripper point and velocity, and the joint-space errors
    ``theta - theta_final``, ``dtheta - dtheta_final``; 40 values. A task other than
    ``reach_state`` is refused (its goal is a point, read by :class:`KinematicObservation`)."""

    n_features = N_TARGET_STATE_FEATURES
    task = "reach_state"

    @staticmethod
    def features(obs: np.ndarray, params: Any) -> np.ndarray:
        return target_state_features(obs, np.asarray(params.lengths, dtype=np.float64))


class TerminalObservation(KinematicObservation):
    """For the point-goal tasks: :class:`KinematicObservation`'s 34 values followed by the 14
    :func:`arm_env.train.features.terminal_features` (the time-to-go pair ``1 / t``, ``log t /
    log N`` and the gripper's position and velocity miss at the horizon's end if the joint
    rates were held, as they are and over ``T``, ``T^2``, ``T = t dt`` the time left); 48
    values. ``N`` and ``dt`` are the environment's (``params.n_steps``, whose phase ``k / N``
    is observation entry 9, and ``params.dt``). ``reach_state`` is refused (its goal is a
    state: :class:`TargetStateObservation`)."""

    n_features = N_FEATURES + N_TERMINAL_FEATURES

    @staticmethod
    def features(obs: np.ndarray, params: Any) -> np.ndarray:
        lengths = np.asarray(params.lengths, dtype=np.float64)
        return np.concatenate((kinematic_features(obs, lengths), terminal_features(
            obs, lengths, int(params.n_steps), float(params.dt))), -1)

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        # the miss over T and T^2 (T >= dt) is at most 1/dt and 1/dt^2 times the miss's bound
        box, dt = self.observation_space, float(self._params.dt)
        scale = np.ones(OBS_DIM + self.n_features)
        scale[OBS_DIM + N_FEATURES + 6:OBS_DIM + N_FEATURES + 10] = 1.0 / dt
        scale[OBS_DIM + N_FEATURES + 10:] = 1.0 / dt ** 2
        self.observation_space = gym.spaces.Box(box.low * scale, box.high * scale,
                                                dtype=np.float64)

    def _check_task(self) -> None:
        if env_task(self.env).name == "reach_state":
            raise ValueError("TerminalObservation predicts a gripper point's miss; a "
                             "reach_state goal is a state: use TargetStateObservation")


SHAPING_WRAPPERS = {"arm_env.train.wrappers.TerminalCostShaping": TerminalCostShaping}
"""Training-only wrappers (the reward) an rl-zoo3 ``env_wrapper`` entry may name
(:mod:`arm_env.train.zoo`); evaluation runs without them."""
OBSERVATION_WRAPPERS = {"arm_env.train.wrappers.KinematicObservation": KinematicObservation,
                        "arm_env.train.wrappers.TargetStateObservation": TargetStateObservation,
                        "arm_env.train.wrappers.TerminalObservation": TerminalObservation}
"""Observation wrappers an ``env_wrapper`` entry may name: part of the policy's input, so
applied in training and in every evaluation of the model."""
ENV_WRAPPERS = {**SHAPING_WRAPPERS, **OBSERVATION_WRAPPERS}


ROBUSTNESS_TRACKS = {
    "nominal": None,
    "motor_noise": lambda env: MotorNoise(env),
    "disturbance": lambda env: TorqueDisturbance(env),
}
"""The leaderboard's tracks: a function wrapping an environment (``None``: unperturbed)."""
