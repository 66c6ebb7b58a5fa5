"""Task-space input features for the imitation learners' MLP and the RL observation wrapper
(docs/imitation.md#features; train/wrappers.py::KinematicObservation).

The goal observation (docs/benchmark.md#rl-ready-ids) gives the joint state, the time phase
and the goal in task space (gripper target, target velocity, obstacle). What the expert's
action depends on most is the gap between the two spaces: where the gripper is and where it
must go. An MLP on the raw observation has to learn the forward kinematics (2.1) from the
demonstrations first; :class:`KinematicFeatures` computes them instead, in the network, so
that the same saved model still takes the plain observation:

* ``sin theta_i``, ``cos theta_i`` (3 + 3);
* the gripper ``e = sum_i l_i (cos theta_i, sin theta_i)`` (2.1) and its velocity
  ``de/dt = sum_i l_i dtheta_i (-sin theta_i, cos theta_i)`` (2 + 2);
* the target error ``e_final - e`` and velocity error ``v_final - de/dt`` (2 + 2);
* the obstacle centre relative to the gripper ``c - e`` and the clearance ``|c - e| - r``
  (2 + 1; zero goal entries for tasks without an obstacle give ``-e`` and ``|e|``).

17 features, standardized with moments of the training data (buffers of the module, saved
with the weights), appended to the standardized observation. Everything is differentiable, so
the Sobolev term on the expert's gains (:func:`arm_env.train.dagger.fit`) passes through.

The kind ``"time_to_go"`` (:func:`time_to_go_features`) appends instead two functions of the
steps left, ``t = N - k = N (1 - phase)``: ``1 / t`` and ``log t / log N``. A finite-horizon
optimal feedback law stiffens as the horizon closes (the norm of the expert's gains along
``reach_speed``'s plans grows about 160-fold from the start to 95 % of the horizon,
docs/imitation.md#the-end-of-the-horizon-2026-12-21),
which an MLP that sees only the phase ``k / N`` must build from a linear input; it reads the
phase alone, so it works behind the mode-gated learner's one-hot too.

The kind ``"terminal"`` (:func:`terminal_features`) appends the two time-to-go values and a
prediction of the terminal errors that the task's final cost weighs: the gripper's position
and velocity errors to the goal at the end of the horizon if the joint rates stayed as they
are (``theta + dtheta T``, ``T = t dt`` the time left), as they are and over ``T`` and
``T^2``. Near the end of a finite horizon the optimal law is close to a gain on the predicted
terminal miss that grows as the time left shrinks (the zero-effort miss of guidance laws);
the MLP is handed that miss and its scaled copies instead of having to extrapolate it from
the state. Kinematics only (2.1): the acceleration the torques cause is left to the network,
which reads the torques. For the point-goal tasks (a ``reach_state`` goal is a state, not a
point).

The kind ``"terminal_accel"`` (:func:`terminal_accel_features`) appends the ``"terminal"``
features, the angular acceleration ``ddtheta = M^-1 (tau - L)`` (2.4) that the torques cause
(the project's own dynamics, :func:`arm_env.dynamics.angular_acceleration_xp`, differentiable
in torch) and the miss predicted with that acceleration held instead of the rates (``theta_T
= theta + dtheta T + ddtheta T^2 / 2``, ``dtheta_T = dtheta + ddtheta T``), as it is and over
``T``, ``T^2``: the final velocity, which the rate-held prediction leaves to the network,
depends on the torques through ``ddtheta`` (docs/imitation.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

FEATURE_KINDS = ("none", "kinematic", "time_to_go", "terminal", "terminal_accel")
N_FEATURES = 17
N_TIME_FEATURES = 2
N_TERMINAL_FEATURES = N_TIME_FEATURES + 12
N_TERMINAL_ACCEL_FEATURES = N_TERMINAL_FEATURES + 3 + 12
N_TARGET_STATE_FEATURES = N_FEATURES + 6
FEATURE_WIDTHS = {"kinematic": N_FEATURES, "time_to_go": N_TIME_FEATURES,
                  "terminal": N_TERMINAL_FEATURES,
                  "terminal_accel": N_TERMINAL_ACCEL_FEATURES}
"""The number of values each kind of feature layer appends to the observation."""
POINT_GOAL_KINDS = ("terminal", "terminal_accel")
"""The kinds that predict a gripper point's miss: for point-goal tasks only (a ``reach_state``
goal is a state)."""
OBS_DIM = 17  # goal observation: state (9), phase (1), goal (7)


def _check_lengths(lengths: Any, where: str) -> list[float]:
    if not isinstance(lengths, list | tuple) or len(lengths) != 3 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)
            and 0 < v <= 100 for v in lengths):
        raise ValueError(f"{where}['lengths'] must be three segment lengths in (0, 100] m, "
                         f"got {lengths!r}")
    return [float(v) for v in lengths]


def _check_steps(n: Any, where: str) -> int:
    if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 10_000_000):
        raise ValueError(f"{where}['n_steps'] must be an integer horizon in [1, 10^7], "
                         f"got {n!r}")
    return n


def _check_dt(dt: Any, where: str) -> float:
    if not (isinstance(dt, int | float) and not isinstance(dt, bool) and np.isfinite(dt)
            and 0 < dt <= 10):
        raise ValueError(f"{where}['dt'] must be a step in (0, 10] s, got {dt!r}")
    return float(dt)


def _check_constants(k: Any, where: str) -> list[float]:
    """``ArmParams.constants`` (docs/model.md#inertia-matrix-and-bias): 12 finite numbers,
    the lengths and the inertia matrix's diagonal ``D`` positive."""
    if not (isinstance(k, list | tuple) and len(k) == 12 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v)
            and abs(v) <= 1e9 for v in k) and all(0 < v for v in k[0:6])):
        raise ValueError(f"{where}['constants'] must be the arm's 12 model constants "
                         f"(ArmParams.constants: lengths and inertia diagonal positive), "
                         f"got {k!r}")
    _check_lengths(list(k[0:3]), where)
    return [float(v) for v in k]


def check_features(spec: Any, where: str = "features") -> dict[str, Any] | None:
    """A feature specification, checked: ``None``, ``{"kind": "kinematic", "lengths": [l1,
    l2, l3]}`` (three finite positive lengths [m]), ``{"kind": "time_to_go", "n_steps": N}``
    (an integer horizon in ``[1, 10^7]``), ``{"kind": "terminal", "lengths": [...],
    "n_steps": N, "dt": dt}`` (``dt`` finite in ``(0, 10]`` s) or ``{"kind":
    "terminal_accel", "constants": [...], "n_steps": N, "dt": dt}`` (``ArmParams.constants``,
    12 numbers, the lengths first)."""
    if spec is None:
        return None
    kind = spec.get("kind") if isinstance(spec, dict) else None
    if kind == "time_to_go":
        return {"kind": "time_to_go", "n_steps": _check_steps(spec.get("n_steps"), where)}
    if kind == "terminal":
        return {"kind": "terminal", "lengths": _check_lengths(spec.get("lengths"), where),
                "n_steps": _check_steps(spec.get("n_steps"), where),
                "dt": _check_dt(spec.get("dt"), where)}
    if kind == "terminal_accel":
        return {"kind": "terminal_accel",
                "constants": _check_constants(spec.get("constants"), where),
                "n_steps": _check_steps(spec.get("n_steps"), where),
                "dt": _check_dt(spec.get("dt"), where)}
    if kind != "kinematic":
        raise ValueError(f"{where} must be None, {{'kind': 'kinematic', 'lengths': [...]}}, "
                         f"{{'kind': 'time_to_go', 'n_steps': N}}, {{'kind': 'terminal', "
                         f"'lengths': [...], 'n_steps': N, 'dt': dt}} or {{'kind': "
                         f"'terminal_accel', 'constants': [...], 'n_steps': N, 'dt': dt}}, "
                         f"got {spec!r}")
    return {"kind": "kinematic", "lengths": _check_lengths(spec.get("lengths"), where)}


def time_to_go_features(obs: Any, n_steps: int) -> Any:
    """``[1 / t, log t / log N]`` of observations ``(..., d >= 10)`` (torch or numpy) whose
    entry 9 is the phase ``k / N``, ``t = N (1 - phase)`` the steps left, at least 1."""
    if isinstance(obs, np.ndarray):
        t = np.maximum(n_steps * (1.0 - obs[..., 9:10]), 1.0)
        return np.concatenate((1.0 / t, np.log(t) / max(np.log(n_steps), 1e-12)), -1)
    import torch

    t = torch.clamp(n_steps * (1.0 - obs[..., 9:10]), min=1.0)
    return torch.cat((1.0 / t, torch.log(t) / max(np.log(n_steps), 1e-12)), -1)


def terminal_features(obs: Any, lengths: Any, n_steps: int, dt: float) -> Any:
    """The 14 ``"terminal"`` features of goal observations ``(..., >= 17)`` (torch or numpy):
    :func:`time_to_go_features` (2), then with ``T = t dt`` the time left and the angles
    ``theta_T = theta + dtheta T`` the joint rates would reach at the horizon's end held
    constant, the predicted misses ``p = e_final - e(theta_T)`` and ``v = v_final -
    de/dt(theta_T, dtheta)`` (2.1) (:func:`kinematic_features`' target errors of that state)
    (2 + 2), then ``p / T, v / T`` and ``p / T^2, v / T^2`` (4 + 4)."""
    cat = np.concatenate if isinstance(obs, np.ndarray) else __import__("torch").cat
    ttg = time_to_go_features(obs, n_steps)
    big_t = dt / ttg[..., 0:1]
    ahead = cat((obs[..., 0:3] + obs[..., 3:6] * big_t, obs[..., 3:17]), -1)
    miss = kinematic_features(ahead, lengths)[..., 10:14]
    return cat((ttg, miss, miss / big_t, miss / big_t ** 2), -1)


def terminal_accel_features(obs: Any, constants: Any, n_steps: int, dt: float) -> Any:
    """The 29 ``"terminal_accel"`` features of goal observations ``(..., >= 17)`` (torch or
    numpy): :func:`terminal_features` (14; the lengths are ``constants[0:3]``), the angular
    acceleration ``ddtheta`` (2.4) of the observed state (3), then the predicted misses
    ``p, v`` with that acceleration held over the time left ``T`` (``theta_T = theta +
    dtheta T + ddtheta T^2 / 2``, ``dtheta_T = dtheta + ddtheta T``) (2 + 2) and ``p / T, v /
    T``, ``p / T^2, v / T^2`` (4 + 4). ``constants``: ``ArmParams.constants``."""
    from arm_env.dynamics import angular_acceleration_xp

    if isinstance(obs, np.ndarray):
        xp, cat = np, np.concatenate
        lengths = np.asarray(constants[0:3], dtype=np.float64)
    else:
        import torch

        xp, cat = torch, torch.cat
        lengths = torch.as_tensor(list(constants[0:3]), dtype=obs.dtype, device=obs.device)
    base = terminal_features(obs, lengths, n_steps, dt)
    big_t = dt / base[..., 0:1]
    accel = angular_acceleration_xp(obs[..., 0:9], constants, xp)
    theta_t = obs[..., 0:3] + obs[..., 3:6] * big_t + 0.5 * accel * big_t ** 2
    ahead = cat((theta_t, obs[..., 3:6] + accel * big_t, obs[..., 6:17]), -1)
    miss = kinematic_features(ahead, lengths)[..., 10:14]
    return cat((base, accel, miss, miss / big_t, miss / big_t ** 2), -1)


def kinematic_features(obs: Any, lengths: Any) -> Any:
    """The 17 features of goal observations ``(..., 17)``: torch tensors (differentiable, in
    the imitation learners' network) or numpy arrays (the RL observation wrapper
    :class:`arm_env.train.wrappers.KinematicObservation`), the same formulas for both."""
    if isinstance(obs, np.ndarray):
        xp, cat = np, np.concatenate
        norm = lambda v: np.linalg.norm(v, axis=-1, keepdims=True)  # noqa: E731
    else:
        import torch

        xp, cat = torch, torch.cat
        norm = lambda v: torch.linalg.vector_norm(v, dim=-1, keepdim=True)  # noqa: E731
    theta, dtheta, goal = obs[..., 0:3], obs[..., 3:6], obs[..., 10:17]
    s, c = xp.sin(theta), xp.cos(theta)
    e = xp.stack(((lengths * c).sum(-1), (lengths * s).sum(-1)), -1)
    lw = lengths * dtheta
    de = xp.stack((-(lw * s).sum(-1), (lw * c).sum(-1)), -1)
    to_obstacle = goal[..., 4:6] - e
    clearance = norm(to_obstacle) - goal[..., 6:7]
    return cat((s, c, e, de, goal[..., 0:2] - e, goal[..., 2:4] - de, to_obstacle,
                clearance), -1)


def target_state_features(obs: Any, lengths: Any) -> Any:
    """The 23 features of ``reach_state`` goal observations ``(..., 17)`` (numpy or torch), whose
    goal is the target state ``[theta_final (3), dtheta_final (3), 0]`` (4.14), not a point:
    the 17 :func:`kinematic_features` measured against the target state's own gripper point
    and gripper velocity (2.1) (for this goal those of :func:`kinematic_features` mix the
    target angles with gripper coordinates), then the joint-space errors
    ``theta - theta_final`` and ``dtheta - dtheta_final`` (6). The obstacle entries are those
    of an absent obstacle (``-e`` and ``|e|``)."""
    if isinstance(obs, np.ndarray):
        cat = np.concatenate
    else:
        import torch

        cat = torch.cat
    state, goal = obs[..., 0:10], obs[..., 10:17]
    at_target = cat((goal[..., 0:6], state[..., 6:10], goal), -1)  # the arm at its target
    gripper = kinematic_features(at_target, lengths)[..., 6:10]  # e_final, de_final/dt
    as_point = cat((state, gripper, 0 * goal[..., 4:7]), -1)  # a point goal, no obstacle
    return cat((kinematic_features(as_point, lengths), state[..., 0:6] - goal[..., 0:6]), -1)


def build_features(spec: dict[str, Any], o_mean: np.ndarray, o_std: np.ndarray,
                   obs: np.ndarray | None = None) -> Any:
    """The feature layer: standardized observation ``z -> [z, standardized features]``.

    ``obs``: training observations, whose features' moments standardize them (``None``: unit
    moments, replaced by the saved buffers when a model is loaded)."""
    import torch
    import torch.nn as nn

    kind = spec["kind"]
    with_lengths = kind in ("kinematic", "terminal")
    width = FEATURE_WIDTHS[kind]

    def compute(o: Any, layer: Any) -> Any:
        if kind == "time_to_go":
            return time_to_go_features(o, spec["n_steps"])
        if kind == "terminal":
            return terminal_features(o, layer.lengths, spec["n_steps"], spec["dt"])
        if kind == "terminal_accel":
            return terminal_accel_features(o, spec["constants"], spec["n_steps"], spec["dt"])
        return kinematic_features(o, layer.lengths)

    class Features(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("o_mean", torch.as_tensor(o_mean, dtype=torch.float32))
            self.register_buffer("o_std", torch.as_tensor(o_std, dtype=torch.float32))
            if with_lengths:
                self.register_buffer("lengths", torch.tensor(spec["lengths"],
                                                             dtype=torch.float32))
            self.register_buffer("f_mean", torch.zeros(width))
            self.register_buffer("f_std", torch.ones(width))

        def forward(self, z: Any) -> Any:
            f = compute(z * self.o_std + self.o_mean, self)
            return torch.cat((z, (f - self.f_mean) / self.f_std), -1)

    layer = Features()
    if obs is not None:
        with torch.no_grad():
            f = compute(torch.as_tensor(obs, dtype=torch.float32), layer)
        std = f.std(0)
        layer.f_mean.copy_(f.mean(0))
        layer.f_std.copy_(torch.where(std > 1e-6, std, torch.ones_like(std)))
    return layer


def feature_net(spec: dict[str, Any] | None, mlp_builder: Any, in_dim: int, out_dim: int,
                hidden: Sequence[int], o_mean: np.ndarray, o_std: np.ndarray,
                obs: np.ndarray | None = None) -> Any:
    """``mlp_builder(in_dim, out_dim, hidden)``, behind the feature layer if ``spec``."""
    import torch.nn as nn

    if spec is None:
        return mlp_builder(in_dim, out_dim, hidden)
    kind = spec["kind"]
    # the time-to-go and terminal layers read the observation's first entries, so they work
    # behind a mode one-hot too; the kinematic layer takes the goal observation only
    if kind == "time_to_go" and in_dim < 10:
        raise ValueError(f"time-to-go features need the phase (observation entry 9), got "
                         f"{in_dim} values")
    if kind in POINT_GOAL_KINDS and in_dim < OBS_DIM:
        raise ValueError(f"terminal features need the goal observation ({OBS_DIM} values "
                         f"first), got {in_dim}")
    if kind == "kinematic" and in_dim != OBS_DIM:
        raise ValueError(f"kinematic features need the goal observation ({OBS_DIM} values), "
                         f"got {in_dim}")
    width = FEATURE_WIDTHS[kind]
    return nn.Sequential(build_features(spec, o_mean, o_std, obs),
                         mlp_builder(in_dim + width, out_dim, hidden))
