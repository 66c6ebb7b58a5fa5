"""Mode labels, the mode gate and the mode-gated BC policy (train/modes.py, train/bc.py)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from arm_env.train.bc import BCPolicy, build_mlp  # noqa: E402
from arm_env.train.modes import (  # noqa: E402
    ModeGate,
    mode_centres,
    mode_labels,
    nearest_mode,
    path_signature,
)


def _plans(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Plans of two windings: the elbow ends near 0 or near 2 pi; ``truth`` says which."""
    truth = rng.integers(0, 2, n)
    t = np.linspace(0.0, 1.0, 101)
    states = np.zeros((n, 101, 9))
    for i, w in enumerate(truth):
        states[i, :, 1] = (2 * np.pi * w + rng.normal(0, 0.1)) * t
        states[i, :, 0] = rng.normal(0, 0.1) * t
    return states, truth


def test_mode_labels_find_the_windings() -> None:
    states, truth = _plans(60, np.random.default_rng(0))
    labels, m = mode_labels(states, 2, seed=0)
    assert m == 2 and labels[0] == 0  # relabelled in order of first appearance
    same = labels == truth if labels[0] == truth[0] else labels != truth
    assert same.all()
    assert np.array_equal(labels, mode_labels(states, 2, seed=0)[0])  # seeded
    assert path_signature(states).shape == (60, 33)
    assert np.array_equal(path_signature(states[0]), path_signature(states)[0])
    # more clusters than modes: still labels 0 .. m - 1 without a gap
    labels, m = mode_labels(states, 5, seed=0)
    assert set(labels.tolist()) == set(range(m))
    assert mode_labels(states, 1, seed=0)[1] == 1
    for bad in (0, 61, 2.0, True):
        with pytest.raises(ValueError, match="modes must be an int"):
            mode_labels(states, bad, seed=0)
    with pytest.raises(ValueError, match="shape"):
        mode_labels(states[..., :3], 2, seed=0)


def test_mode_centres_and_the_nearest_mode_of_a_new_plan() -> None:
    states, windings = _plans(40, np.random.default_rng(1))
    labels, m = mode_labels(states, 2, seed=0)
    centres = mode_centres(states, labels, m)
    assert centres.shape == (2, 33)
    np.testing.assert_allclose(centres[1], path_signature(states[labels == 1]).mean(0))
    # every training plan is nearest its own mode's centre; a new plan of either winding
    # is given that winding's mode, at the distance to its centre
    assert [nearest_mode(centres, x)[0] for x in states] == labels.tolist()
    new, truth = _plans(10, np.random.default_rng(2))
    winding_of_mode = {int(lab): int(w) for lab, w in zip(labels, windings)}
    for x, t in zip(new, truth):
        c, d = nearest_mode(centres, x)
        assert winding_of_mode[c] == t
        assert d == pytest.approx(np.linalg.norm(path_signature(x) - centres[c]))


def _gated_policy(rng: np.random.Generator) -> BCPolicy:
    """A gate that reads the sign of the first observation entry, and a policy whose action
    is its mode's one-hot (weights set by hand): the action says which mode is held."""
    obs = rng.normal(size=(400, 4)).astype(np.float32)
    gate = ModeGate.fit(obs, (obs[:, 0] > 0).astype(int), 2, seed=0, hidden=(16,), steps=400)
    net = build_mlp(4 + 2, 3, [8])
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net[-1].bias.zero_()
        first, last = net[0], net[-1]
        first.weight[0, 4], first.weight[1, 5] = 1.0, 1.0  # hidden units = the one-hot
        last.weight[0, 0], last.weight[1, 1] = 1.0, 1.0
    z = np.zeros(6, np.float32)
    return BCPolicy(net, z, np.ones(6, np.float32), np.zeros(3, np.float32),
                    np.ones(3, np.float32), np.full(3, -10.0), np.full(3, 10.0),
                    {"observation": "goal"}, {"hidden": [8]}, gate)


def test_the_mode_is_picked_at_the_episode_start_and_held(tmp_path) -> None:
    pol = _gated_policy(np.random.default_rng(1))
    pos, neg = np.array([2.0, 0, 0, 0]), np.array([-2.0, 0, 0, 0])
    assert list(pol.gate.modes(np.stack([pos, neg]))) == [1, 0]
    a, state = pol.predict(pos, None, np.array([True]))
    assert list(state) == [1] and a[1] > a[0]
    # later steps keep the episode's mode whatever the observation ...
    a, state = pol.predict(neg, state, np.array([False]))
    assert list(state) == [1] and a[1] > a[0]
    # ... until a new episode starts
    a, state = pol.predict(neg, state, np.array([True]))
    assert list(state) == [0] and a[0] > a[1]
    # batches: one mode per episode, restarted where episode_start says so
    a, state = pol.predict(np.stack([pos, neg]), None, None)
    a, state = pol.predict(np.stack([neg, pos]), state, np.array([False, True]))
    assert list(state) == [1, 1]
    for bad in (np.array([2]), np.array([0.5]), np.array([0, 1, 0])):
        with pytest.raises(ValueError, match="state must be the modes"):
            pol.predict(pos, bad, None)
    with pytest.raises(ValueError, match="episode_start"):
        pol.predict(np.stack([pos, neg, pos]), np.array([0, 1, 0]), np.array([True, False]))
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        pol.predict(np.zeros(6), None, None)  # the observation without the one-hot
    # saved and loaded: the same gate and the same actions
    path = pol.save(tmp_path / "m.pt")
    back = BCPolicy.load(path)
    assert back.gate is not None and back.gate.n_modes == 2
    obs = np.random.default_rng(2).normal(size=(20, 4))
    assert np.array_equal(back.predict(obs)[0], pol.predict(obs)[0])
    assert np.array_equal(back.gate.modes(obs), pol.gate.modes(obs))


def test_a_model_file_with_a_broken_gate_is_refused(tmp_path) -> None:
    pol = _gated_policy(np.random.default_rng(1))
    payload = torch.load(pol.save(tmp_path / "m.pt"), weights_only=True)
    for key, value, why in (("gate_n_modes", 0, "gate_n_modes"),
                            ("gate_obs_std", torch.zeros(4), "gate_obs_std is not positive"),
                            ("gate_obs_mean", torch.zeros(3), "gate_obs_mean"),
                            ("gate_hidden", [32], "gate weights do not fit")):
        torch.save({**payload, key: value}, tmp_path / "bad.pt")
        with pytest.raises(ValueError, match=why):
            BCPolicy.load(tmp_path / "bad.pt")
