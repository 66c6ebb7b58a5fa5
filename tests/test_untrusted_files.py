"""Loading a file never runs code: crafted BC models and leaderboard records are refused with
a clear error before any of their content runs; SB3 files (pickles by SB3's design) are loaded
only from the path the user names, and any SB3 algorithm loads (SAC, rl-zoo3's layout).

Every crafted file carries a harmless payload that would write a marker file if unpickled;
each test asserts the marker is never written.
"""

from __future__ import annotations

import base64
import json
import os
import pickle
import shlex
import warnings
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
torch.set_num_threads(1)

from arm_env.tasks import Task  # noqa: E402
from arm_env.train import evaluation, policies  # noqa: E402
from arm_env.train import leaderboard as lb  # noqa: E402
from arm_env.train import suite as suite_mod  # noqa: E402
from arm_env.train.bc import BCPolicy, build_mlp  # noqa: E402
from arm_env.train.common import ENV_ID, make_env  # noqa: E402
from arm_env.train.ppo import (  # noqa: E402
    MissingNormalizationWarning,
    SB3Policy,
    detect_algorithm,
    read_sb3_data,
    vecnormalize_candidates,
)


class Payload:
    """Unpickling this runs ``os.system`` and writes ``marker``: what a crafted file does."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"echo pwned > {shlex.quote(str(self.marker))}",))


@pytest.fixture
def marker(tmp_path: Path) -> Path:
    path = tmp_path / "MARKER"
    # the payload works: unpickling it writes the marker (so its absence below means something)
    pickle.loads(pickle.dumps(Payload(tmp_path / "probe")))
    assert (tmp_path / "probe").exists()
    return path


def _tiny_bc(path: Path) -> BCPolicy:
    net = build_mlp(17, 3, [8])
    policy = BCPolicy(net, np.zeros(17), np.ones(17), np.zeros(3), np.ones(3),
                      np.full(3, -1000.0), np.full(3, 1000.0),
                      {"observation": "goal", "dt": 0.01}, {"hidden": [8]})
    policy.save(path)
    return policy


# ---------------------------------------------------------------------- BC models
def test_bc_file_is_tensors_and_plain_containers(tmp_path: Path) -> None:
    policy = _tiny_bc(tmp_path / "bc.pt")
    raw = torch.load(tmp_path / "bc.pt", weights_only=True)  # no pickle beyond tensors
    assert raw["format"] == "arm-rod-bc-v2" and isinstance(raw["obs_mean"], torch.Tensor)
    assert json.loads(raw["env_kwargs_json"]) == {"observation": "goal", "dt": 0.01}
    loaded = BCPolicy.load(tmp_path / "bc.pt")
    obs = np.random.default_rng(0).normal(size=(4, 17))
    np.testing.assert_array_equal(loaded.predict(obs)[0], policy.predict(obs)[0])


def _crafted_bc(kind: str, path: Path, marker: Path) -> None:
    if kind == "torch.save with payload":  # passes a naive format check
        torch.save({"format": "arm-rod-bc-v2", "state_dict": Payload(marker)}, path)
    elif kind == "raw pickle":
        path.write_bytes(pickle.dumps(Payload(marker)))
    elif kind == "old v1 format":  # an older version's model: numpy arrays need pickle
        torch.save({"format": "arm-rod-bc-v1", "obs_mean": np.zeros(17),
                    "meta": Payload(marker)}, path)
    else:
        path.write_text("not a model")


@pytest.mark.parametrize("kind", ["torch.save with payload", "raw pickle", "old v1 format",
                                  "text"])
def test_crafted_bc_model_is_refused_and_runs_nothing(kind: str, tmp_path: Path,
                                                       marker: Path) -> None:
    path = tmp_path / "evil.pt"
    _crafted_bc(kind, path, marker)
    with pytest.raises(ValueError, match=r"not a BC model file: .*evil\.pt"):
        BCPolicy.load(path)
    assert not marker.exists()


def test_bc_file_with_wrong_contents_is_refused(tmp_path: Path) -> None:
    _tiny_bc(tmp_path / "bc.pt")
    raw = torch.load(tmp_path / "bc.pt", weights_only=True)
    raw["obs_std"] = torch.zeros(17)
    torch.save(raw, tmp_path / "zero_std.pt")
    with pytest.raises(ValueError, match="std is not positive"):
        BCPolicy.load(tmp_path / "zero_std.pt")
    raw = torch.load(tmp_path / "bc.pt", weights_only=True)
    raw["hidden"] = [16]
    torch.save(raw, tmp_path / "wrong_hidden.pt")
    with pytest.raises(ValueError, match="weights do not fit"):
        BCPolicy.load(tmp_path / "wrong_hidden.pt")
    with pytest.raises(FileNotFoundError, match="missing.pt not found"):
        BCPolicy.load(tmp_path / "missing.pt")


def test_leaderboard_refuses_a_crafted_bc_model_in_one_line(tmp_path: Path, marker: Path,
                                                            capsys) -> None:
    evil = tmp_path / "evil.pt"
    _crafted_bc("torch.save with payload", evil, marker)
    rc = lb.main(["--quick", "--no-train", "--policy", f"x={evil}", "--out",
                  str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not marker.exists()
    assert err.startswith("arm-rod leaderboard: error: policy x: not a BC model file")
    assert str(evil) in err and "\n" not in err
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------------- leaderboard records
def test_legacy_records_pickle_is_never_loaded(tmp_path: Path, marker: Path, capsys) -> None:
    work = tmp_path / "work"
    work.mkdir()
    (work / "records.pkl").write_bytes(pickle.dumps({"records": Payload(marker)}))
    rc = lb.main(["--redraw", "--work", str(work), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not marker.exists()
    assert str(work / "records.npz") in err and "records.pkl" in err and "not loaded" in err
    assert "\n" not in err


@pytest.mark.parametrize("kind", ["object array", "pickle renamed"])
def test_crafted_records_file_is_refused(kind: str, tmp_path: Path, marker: Path,
                                         capsys) -> None:
    work = tmp_path / "work"
    work.mkdir()
    path = work / "records.npz"
    if kind == "object array":
        with open(path, "wb") as f:
            np.savez(f, meta=np.array([Payload(marker)], dtype=object), paths=np.zeros((0, 2)),
                     offsets=np.zeros(1, dtype=np.int64))
    else:
        path.write_bytes(pickle.dumps(Payload(marker)))
    rc = lb.main(["--redraw", "--work", str(work), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and not marker.exists()
    assert err.startswith("arm-rod leaderboard: error: not a leaderboard records file: ")
    assert str(path) in err


# ---------------------------------------------------------------------- SB3 models
@pytest.fixture(scope="module")
def sac_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny SAC model: a few steps on the goal-observation environment at dt = 1e-2."""
    from stable_baselines3 import SAC

    env = make_env(observation="goal", dt=0.01, horizon=0.1)
    model = SAC("MlpPolicy", env, learning_starts=4, batch_size=4, buffer_size=64,
                policy_kwargs={"net_arch": [8, 8]}, device="cpu", seed=0)
    model.learn(8)
    path = tmp_path_factory.mktemp("sac") / "sac.zip"
    model.save(path)
    return path


def test_sac_model_is_detected_and_scored_by_the_leaderboard(sac_zip: Path) -> None:
    assert detect_algorithm(read_sb3_data(sac_zip)) == "SAC"
    with pytest.warns(MissingNormalizationWarning, match="if it was trained with them"):
        entry = policies.entry_from_spec("sac", str(sac_zip))
    assert entry.observation == "goal" and "SB3 SAC model" in entry.description
    suite = suite_mod.load_suite(quick=True)
    task = Task.from_dict(suite["episodes"][0]["task"])
    res = evaluation.run_episode(entry, task, 0, "nominal", suite["env"])
    assert np.isfinite(res["return"]) and res["path"].shape == (101, 2)
    # the zero policy's return differs: the SAC actions were really applied
    zero = evaluation.run_episode(policies.builtin_entries()[0], task, 0, "nominal", suite["env"])
    assert res["return"] != pytest.approx(zero["return"])
    # ALGO:path names the algorithm; a wrong one is a clear error
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # vecnormalize="none": no warning
        assert policies.entry_from_spec("sac", f"SAC:{sac_zip}", "none").observation == "goal"
    with pytest.raises(ValueError, match=r"policy p: cannot load SB3 model .*sac\.zip as PPO"):
        policies.entry_from_spec("p", f"PPO:{sac_zip}", "none")


@pytest.mark.parametrize("algo", ["PPO", "A2C", "TD3"])
def test_algorithm_is_read_from_the_zip(algo: str, tmp_path: Path) -> None:
    import stable_baselines3 as sb3

    model = getattr(sb3, algo)("MlpPolicy", make_env(observation="state"), device="cpu",
                               **({"buffer_size": 10} if algo == "TD3" else
                                  {"n_steps": 8, "batch_size": 8} if algo == "PPO" else
                                  {"n_steps": 8}))
    model.save(tmp_path / "m.zip")
    assert detect_algorithm(read_sb3_data(tmp_path / "m.zip")) == algo


def test_unit_action_model_without_records_is_scaled_to_the_bound(tmp_path: Path) -> None:
    from gymnasium.wrappers import RescaleAction
    from stable_baselines3 import PPO

    env = RescaleAction(make_env(observation="goal"), -1.0, 1.0)
    PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu", seed=0).save(tmp_path / "m.zip")
    policy = SB3Policy(tmp_path / "m.zip", vecnormalize="none")
    obs = np.random.default_rng(2).normal(size=(5, 17))
    unit = policy.model.predict(obs.astype(np.float32), deterministic=True)[0]
    np.testing.assert_allclose(policy.predict(obs)[0], 1000.0 * np.clip(unit, -1, 1))


def _vecnormalize(path: Path) -> object:
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    vn = VecNormalize(DummyVecEnv([lambda: make_env(observation="goal")]))
    vn.obs_rms.mean = np.linspace(-1.0, 1.0, 17)
    vn.obs_rms.var = np.linspace(0.5, 4.0, 17)
    vn.save(path)
    return vn


def _zoo_run(root: Path, sac_zip: Path) -> Path:
    """rl-zoo3's layout: logs/sac/<ENV_ID>_1/{<ENV_ID>.zip, best_model.zip, <ENV_ID>/...}."""
    import shutil

    import yaml

    run = root / "logs" / "sac" / f"{ENV_ID}_1"
    (run / ENV_ID).mkdir(parents=True)
    shutil.copy(sac_zip, run / f"{ENV_ID}.zip")
    shutil.copy(sac_zip, run / "best_model.zip")
    _vecnormalize(run / ENV_ID / "vecnormalize.pkl")
    # rl-zoo3 dumps OrderedDicts (python tags); they are read as plain data, nothing runs
    (run / ENV_ID / "config.yml").write_text(yaml.dump(OrderedDict(
        [("n_timesteps", 8), ("normalize", True), ("policy", "MlpPolicy")])))
    (run / ENV_ID / "args.yml").write_text(yaml.dump(OrderedDict(
        [("algo", "sac"), ("env", ENV_ID),
         ("env_kwargs", {"observation": "goal", "dt": 0.01})])))
    return run


def test_rl_zoo3_layout_finds_model_and_statistics(tmp_path: Path, sac_zip: Path) -> None:
    run = _zoo_run(tmp_path, sac_zip)
    obs = np.random.default_rng(1).normal(size=(3, 17))
    for spec in (run, run / f"{ENV_ID}.zip", run / "best_model.zip"):
        with warnings.catch_warnings():
            warnings.simplefilter("error", MissingNormalizationWarning)
            policy = SB3Policy(spec)
        assert policy.algo == "SAC" and policy.control_dt == 0.01
        assert policy.vecnormalize_path == run / ENV_ID / "vecnormalize.pkl"
        want = policy.model.predict(policy.vecnormalize.normalize_obs(obs).astype(np.float32),
                                    deterministic=True)[0]
        np.testing.assert_allclose(policy.predict(obs)[0], want)
        raw = policy.model.predict(obs.astype(np.float32), deterministic=True)[0]
        assert not np.allclose(policy.predict(obs)[0], raw)  # the statistics are applied
    assert SB3Policy(run).model_path == run / f"{ENV_ID}.zip"


def test_missing_statistics_of_a_normalized_run_warn_loudly(tmp_path: Path,
                                                            sac_zip: Path) -> None:
    run = _zoo_run(tmp_path, sac_zip)
    (run / ENV_ID / "vecnormalize.pkl").unlink()
    with pytest.warns(MissingNormalizationWarning, match=r"it was trained with them .*"
                      r"config\.yml: normalize True.*scores will be wrong"):
        policy = SB3Policy(run)
    assert policy.vecnormalize is None
    with warnings.catch_warnings():
        warnings.simplefilter("error", MissingNormalizationWarning)
        SB3Policy(run, vecnormalize="none")  # said explicitly: no warning


def test_rl_zoo3_yaml_python_tags_run_nothing(tmp_path: Path, sac_zip: Path,
                                              marker: Path) -> None:
    run = _zoo_run(tmp_path, sac_zip)
    (run / ENV_ID / "config.yml").write_text(
        f"!!python/object/apply:os.system [{json.dumps(f'echo pwned > {marker}')}]\n")
    policy = SB3Policy(run)  # the config reads as a plain list: no normalize setting in it
    assert policy.vecnormalize is not None and not marker.exists()


def test_statistics_are_looked_up_only_in_the_models_own_folder(tmp_path: Path, sac_zip: Path,
                                                                marker: Path) -> None:
    import shutil

    run = tmp_path / "downloads" / "run"
    run.mkdir(parents=True)
    shutil.copy(sac_zip, run / "model.zip")
    # crafted statistics where the user named nothing: the parent folder, a sibling folder,
    # a sub-folder of another name
    for place in (tmp_path / "downloads", tmp_path / "downloads" / "other", run / "stats"):
        place.mkdir(exist_ok=True)
        (place / "vecnormalize.pkl").write_bytes(pickle.dumps(Payload(marker)))
    assert all(p.parent in (run, run / ENV_ID) for p in vecnormalize_candidates(run / "model.zip"))
    with pytest.warns(MissingNormalizationWarning):
        policy = SB3Policy(run / "model.zip")
    assert policy.vecnormalize is None and not marker.exists()


def test_crafted_sb3_zip_is_refused_before_loading(tmp_path: Path, marker: Path) -> None:
    import zipfile

    blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()
    data = {"policy_class": {":type:": "<class 'abc.ABCMeta'>", ":serialized:": blob},
            "observation_space": {":type:": "<class 'gymnasium.spaces.box.Box'>",
                                  ":serialized:": blob, "_shape": [5]}}
    path = tmp_path / "evil.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("data", json.dumps(data))
    with pytest.raises(ValueError, match="cannot tell the algorithm"):
        SB3Policy(path)
    with pytest.raises(ValueError, match=r"observes shape \(5,\)"):
        SB3Policy(path, algo="SAC")
    (tmp_path / "notzip.zip").write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(ValueError, match="not an SB3 model file"):
        SB3Policy(tmp_path / "notzip.zip")
    assert not marker.exists()


def test_help_and_readme_say_sb3_files_run_code(capsys) -> None:
    with pytest.raises(SystemExit):
        lb.main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "RUNS CODE when loaded" in text and "F/S/vecnormalize.pkl (rl-zoo3" in text
    from arm_env.train import ppo

    with pytest.raises(SystemExit):
        ppo.main(["--help"])
    assert "run code when loaded" in " ".join(capsys.readouterr().out.split())
    readme = " ".join((Path(__file__).parents[1] / "README.md").read_text().split())
    assert "runs code when loaded" in readme
