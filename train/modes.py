"""Modes of the expert's plans and the gate that picks one per episode (docs/imitation.md).

The arm's joints have no limits and the optimum of many instances winds a joint through more
than a turn, so the expert's plans fall into modes (local optima of different windings) and
the plan is not a smooth function of the instance (``scripts/plan_modes.py``). A policy that
must average across a mode boundary steers between the modes. The mode-gated learner
(``arm-rod dagger --methods mbcs``) therefore

1. labels each expert plan with its mode, :func:`mode_labels` (k-means on the joint angles
   of the plan at every 10th step, ``scipy.cluster.vq.kmeans2`` with k-means++ and a seed);
2. fits a :class:`ModeGate`, an MLP classifier from the episode's first observation (start
   state and goal) to the mode (cross-entropy, Adam);
3. fits BC + Sobolev (:func:`arm_env.train.dagger.fit`) on observations with the one-hot
   mode appended, so that the policy is a smooth function within each mode.

At run time the gate picks the mode once, at the first step of the episode, and the policy
keeps it in SB3's ``state`` (as a recurrent policy keeps its memory), so a caller must pass
the returned ``state`` back with ``episode_start``, as SB3 and :func:`arm_env.rollout.
rollout_episode` do.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

GATE_STEPS = 3000
"""Adam steps of the gate's fit (batch 256, learning rate 1e-3)."""


def path_signature(states: np.ndarray) -> np.ndarray:
    """The joint angles of plans ``(n, N + 1, 9)`` (or one plan) at every 10th step,
    flattened per plan: what :func:`mode_labels` clusters."""
    states = np.asarray(states, dtype=np.float64)
    if states.ndim == 2:
        return states[::10, :3].reshape(-1)
    return states[:, ::10, :3].reshape(len(states), -1)


def mode_labels(states: np.ndarray, k: int, seed: int) -> tuple[np.ndarray, int]:
    """Mode labels of plans ``(n, N + 1, 9)``: k-means (k-means++, ``seed``) on their
    :func:`path_signature`, relabelled ``0 .. m - 1`` in order of first appearance with the
    empty clusters dropped. Returns the labels ``(n,)`` and ``m``.

    Raises:
        ValueError: ``k`` is not an int in ``[1, n]``.
    """
    from scipy.cluster.vq import kmeans2

    states = np.asarray(states, dtype=np.float64)
    if states.ndim != 3 or states.shape[2] != 9:
        raise ValueError(f"states must have shape (n, N + 1, 9), got {states.shape}")
    n = len(states)
    if not (isinstance(k, int) and not isinstance(k, bool) and 1 <= k <= n):
        raise ValueError(f"modes must be an int in [1, {n}] (the number of plans), got {k!r}")
    if k == 1:
        return np.zeros(n, dtype=np.int64), 1
    _, raw = kmeans2(path_signature(states), k, seed=seed, minit="++")
    _, first = np.unique(raw, return_index=True)
    order = raw[np.sort(first)]
    relabel = {int(c): i for i, c in enumerate(order)}
    return np.array([relabel[int(c)] for c in raw], dtype=np.int64), len(order)


def mode_centres(states: np.ndarray, labels: np.ndarray, n_modes: int) -> np.ndarray:
    """Each mode's centre ``(n_modes, d)``: the mean :func:`path_signature` of its plans
    ``(n, N + 1, 9)`` (labels from :func:`mode_labels`; every mode non-empty)."""
    sig = path_signature(states)
    labels = np.asarray(labels)
    return np.stack([sig[labels == c].mean(0) for c in range(n_modes)])


def nearest_mode(centres: np.ndarray, states: np.ndarray) -> tuple[int, float]:
    """The mode whose centre (:func:`mode_centres`) is nearest to one plan ``(N + 1, 9)``,
    and the Euclidean distance to it (rad, over the path signature)."""
    d = np.sqrt(((np.asarray(centres) - path_signature(states)) ** 2).sum(1))
    c = int(d.argmin())
    return c, float(d[c])


class ForcedGate:
    """A stand-in for a :class:`ModeGate` whose mode can be forced: ``mode = None`` gives
    the wrapped gate's own choice, an int that mode for every observation. ``picked``
    collects every mode it returned (the probes read it)."""

    def __init__(self, gate: ModeGate, mode: int | None = None) -> None:
        self.gate, self.mode, self.n_modes = gate, mode, gate.n_modes
        self.picked: list[int] = []

    def modes(self, obs: np.ndarray) -> np.ndarray:
        out = self.gate.modes(obs) if self.mode is None else np.full(len(obs), self.mode)
        self.picked.extend(int(c) for c in out)
        return out

    def one_hot(self, modes: np.ndarray) -> np.ndarray:
        return self.gate.one_hot(modes)


class ModeGate:
    """An MLP classifier from an episode's first observation to the mode of its plan.

    Attributes:
        n_modes: the number of modes ``m``; the policy's input gets ``m`` one-hot columns.
    """

    def __init__(self, net: Any, obs_mean: np.ndarray, obs_std: np.ndarray,
                 hidden: Sequence[int], n_modes: int) -> None:
        self.net = net.eval()
        self.obs_mean = np.asarray(obs_mean, dtype=np.float32)
        self.obs_std = np.asarray(obs_std, dtype=np.float32)
        self.hidden = [int(w) for w in hidden]
        self.n_modes = int(n_modes)

    @classmethod
    def fit(cls, first_obs: np.ndarray, labels: np.ndarray, n_modes: int, seed: int,
            hidden: Sequence[int] = (256, 256), steps: int = GATE_STEPS) -> ModeGate:
        """Fit the gate on the plans' first observations and their mode labels."""
        import torch

        from arm_env.train.bc import _moments, build_mlp

        torch.manual_seed(seed)
        rng = np.random.default_rng([seed, 7])
        obs = np.asarray(first_obs, dtype=np.float32)
        mean, std = _moments(obs)
        z = torch.from_numpy((obs - mean) / std)
        y = torch.from_numpy(np.asarray(labels, dtype=np.int64))
        net = build_mlp(obs.shape[1], n_modes, hidden)
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        for _ in range(steps if n_modes > 1 else 0):
            idx = torch.from_numpy(rng.integers(0, len(obs), size=min(256, len(obs))))
            loss = torch.nn.functional.cross_entropy(net(z[idx]), y[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
        return cls(net, mean, std, hidden, n_modes)

    def modes(self, obs: np.ndarray) -> np.ndarray:
        """The mode of each observation ``(n, d)`` (the most probable class)."""
        import torch

        z = (np.asarray(obs, dtype=np.float32) - self.obs_mean) / self.obs_std
        with torch.no_grad():
            return self.net(torch.from_numpy(z)).argmax(1).numpy().astype(np.int64)

    def one_hot(self, modes: np.ndarray) -> np.ndarray:
        """``(n, m)`` float32 one-hot rows of ``modes``."""
        return np.eye(self.n_modes, dtype=np.float32)[np.asarray(modes, dtype=np.int64)]

    def payload(self) -> dict[str, Any]:
        """Tensors and numbers for a model file (read back by :meth:`from_payload`)."""
        import torch

        return {"gate_state_dict": {k: v.detach().cpu().clone()
                                    for k, v in self.net.state_dict().items()},
                "gate_hidden": list(self.hidden), "gate_n_modes": self.n_modes,
                "gate_obs_mean": torch.from_numpy(self.obs_mean.copy()),
                "gate_obs_std": torch.from_numpy(self.obs_std.copy())}

    @classmethod
    def from_payload(cls, payload: dict[str, Any], obs_dim: int) -> ModeGate:
        """The gate of a model file; ``ValueError`` naming the bad entry otherwise."""
        import torch

        from arm_env.train.bc import build_mlp

        m, hidden = payload.get("gate_n_modes"), payload.get("gate_hidden")
        if not (isinstance(m, int) and not isinstance(m, bool) and m >= 1):
            raise ValueError("gate_n_modes is not an int >= 1")
        if not isinstance(hidden, list) or not all(
                isinstance(w, int) and not isinstance(w, bool) and w >= 1 for w in hidden):
            raise ValueError("gate_hidden is not a list of layer widths")
        vec = {}
        for key in ("gate_obs_mean", "gate_obs_std"):
            v = payload.get(key)
            if not isinstance(v, torch.Tensor) or v.shape != (obs_dim,) \
                    or not v.is_floating_point() or not torch.all(torch.isfinite(v)):
                raise ValueError(f"{key} is not a finite float vector of length {obs_dim}")
            vec[key] = v.numpy().copy()
        if np.any(vec["gate_obs_std"] <= 0):
            raise ValueError("gate_obs_std is not positive")
        state = payload.get("gate_state_dict")
        if not isinstance(state, dict) or not all(
                isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
            raise ValueError("gate_state_dict is not a dict of tensors")
        net = build_mlp(obs_dim, m, hidden)
        try:
            net.load_state_dict(state)
        except RuntimeError as exc:
            raise ValueError(f"gate weights do not fit an MLP {obs_dim} -> {hidden} -> {m}: "
                             f"{str(exc).splitlines()[0]}") from None
        return cls(net, vec["gate_obs_mean"], vec["gate_obs_std"], hidden, m)
