"""The imitation learners' task-space features (train/features.py): the same kinematics as the
model, a saved model with them reloads to the same predictions, bad settings are refused."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from arm_env.dynamics import gripper_velocity  # noqa: E402
from arm_env.env import gripper_xy  # noqa: E402
from arm_env.params import ArmParams  # noqa: E402
from arm_env.tasks import sample_task  # noqa: E402
from arm_env.train import dagger  # noqa: E402
from arm_env.train.bc import BCPolicy  # noqa: E402
from arm_env.train.features import N_FEATURES, check_features, kinematic_features  # noqa: E402

PARAMS = ArmParams(dt=1e-2)


def test_features_are_the_models_kinematics() -> None:
    rng = np.random.default_rng(0)
    task = sample_task("obstacle", rng, PARAMS)
    goal = task.goal()
    for _ in range(5):
        x = rng.normal(size=9) * [1, 1, 1, 3, 3, 3, 10, 10, 10]
        obs = np.concatenate((x, [0.3], goal))
        f = kinematic_features(torch.tensor(obs), torch.tensor(PARAMS.lengths)).numpy()
        assert f.shape == (N_FEATURES,)
        e, de = np.array(gripper_xy(PARAMS, x)), gripper_velocity(PARAMS, x)
        np.testing.assert_allclose(f[:6], np.r_[np.sin(x[:3]), np.cos(x[:3])], atol=1e-12)
        np.testing.assert_allclose(f[6:10], np.r_[e, de], atol=1e-6)  # kernel vs numpy
        np.testing.assert_allclose(f[10:12], goal[:2] - e, atol=1e-6)
        np.testing.assert_allclose(f[16], np.linalg.norm(goal[4:6] - e) - goal[6], atol=1e-6)


def test_feature_model_saves_and_reloads(tmp_path) -> None:
    rng = np.random.default_rng(1)
    obs = np.concatenate((rng.normal(size=(64, 9)), rng.uniform(size=(64, 1)),
                          np.tile(sample_task("reach_point", rng, PARAMS).goal(), (64, 1))), 1)
    act = rng.normal(size=(64, 3)) * 20
    cfg = dagger.ImitationConfig(hidden=(16,), steps=20, features="kinematic").validate()
    pol = dagger.fit(obs, act, cfg, seed=0, bound=150.0, meta={"dt": 1e-2})
    assert pol.meta["features"] == {"kind": "kinematic", "lengths": list(PARAMS.lengths)}
    path = pol.save(tmp_path / "m.pt")
    again = BCPolicy.load(path)
    np.testing.assert_array_equal(again.predict(obs)[0], pol.predict(obs)[0])
    # the features' moments are the training data's (saved with the weights)
    layer = again.net[0]
    f = kinematic_features(torch.tensor(obs, dtype=torch.float32), layer.lengths)
    np.testing.assert_allclose(layer.f_mean.numpy(), f.mean(0).numpy(), rtol=1e-5, atol=1e-6)


def test_bad_feature_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="features must be one of"):
        dagger.ImitationConfig(features="fourier").validate()
    with pytest.raises(ValueError, match="lengths"):
        check_features({"kind": "kinematic", "lengths": [0.7, float("nan"), 1.6]})
    with pytest.raises(ValueError, match="kinematic"):
        check_features({"kind": "polar"})
