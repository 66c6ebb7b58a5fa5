"""``arm-rod grid --quick``: serial and Ray give the same curves, a rerun skips finished
jobs, the report is written, a job's model scores the same through ``SB3Policy``; the
rl-zoo3-format hyperparameter files load in rl-zoo3 and in the grid; ``SB3Policy`` reads an
rl-zoo3 run on an RL-ready id at that id's settings."""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
from collections import OrderedDict
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("matplotlib")

ROOT = Path(__file__).resolve().parents[1]
ENV_ID = "ArmRod-ReachPoint-v0"


def _points(out: Path, algo: str, seed: int) -> list[dict]:
    curve = json.loads((out / "runs" / ENV_ID / algo / f"s{seed}" / "curve.json").read_text())
    return [{k: v for k, v in p.items() if "wall" not in k} for p in curve["points"]]


@pytest.fixture(scope="module")
def serial_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from arm_env.train.grid import main

    out = tmp_path_factory.mktemp("grid") / "serial"
    assert main(["--quick", "--backend", "serial", "--algos", "ppo,sac", "--seeds", "0,1",
                 "--out", str(out), "--no-progress"]) == 0
    return out


def test_quick_serial_grid_writes_jobs_and_report(serial_grid: Path) -> None:
    from arm_env.train.grid import EVAL_SEED0

    for algo in ("ppo", "sac"):
        for seed in (0, 1):
            folder = serial_grid / "runs" / ENV_ID / algo / f"s{seed}"
            assert {"model.zip", "vecnormalize.pkl", "meta.json", "curve.json",
                    "job.json"} <= {p.name for p in folder.iterdir()}
            curve = json.loads((folder / "curve.json").read_text())
            pts = curve["points"]
            assert pts[0]["timesteps"] == 0 and pts[-1]["timesteps"] == curve["timesteps"] >= 256
            assert curve["eval_seeds"] == [EVAL_SEED0, EVAL_SEED0 + 1]
            for p in pts:
                assert len(p["j_ratios"]) == 2 and min(p["j_ratios"]) > 1.0 - 1e-6
                assert 0.0 <= p["success_rate"] <= 1.0
            assert curve["steps_per_s"] > 0 and curve["train_wall_s"] > 0
    # J* solved by the grid equals the committed cache of the same instances
    cached = json.loads((ROOT / "results" / "rl_grid" / "expert" / f"{ENV_ID}.json").read_text())
    solved = json.loads((serial_grid / "expert" / f"{ENV_ID}.json").read_text())
    for seed, j in solved.items():
        assert j == pytest.approx(cached[seed], rel=1e-9)
    # seeds differ, so their curves do
    assert _points(serial_grid, "ppo", 0) != _points(serial_grid, "ppo", 1)
    report = serial_grid.with_suffix(".md").read_text()
    assert "| ArmRod-ReachPoint-v0 | ppo | 0,1 |" in report
    assert "| ArmRod-ReachPoint-v0 | sac | 0,1 |" in report
    # the commands name the output folder and the --quick settings that differ from the file
    assert f"--out {serial_grid.as_posix()}`" in report
    assert "differ from `train/hyperparams/ppo.yml`: " in report and "`n_envs: 2`" in report
    assert serial_grid.with_suffix(".png").stat().st_size > 10_000


def test_ray_gives_the_serial_curves_and_rerun_skips(serial_grid: Path, tmp_path: Path) -> None:
    pytest.importorskip("ray")
    from arm_env.train.grid import main, make_jobs, run_grid

    out = tmp_path / "ray"
    (out / "expert").mkdir(parents=True)
    shutil.copy(serial_grid / "expert" / f"{ENV_ID}.json", out / "expert")
    assert main(["--quick", "--backend", "ray", "--workers", "2", "--algos", "ppo,sac",
                 "--seeds", "0,1", "--out", str(out), "--no-progress"]) == 0
    for algo in ("ppo", "sac"):
        for seed in (0, 1):
            assert _points(out, algo, seed) == _points(serial_grid, algo, seed)
    # a rerun skips every finished job and rewrites nothing
    model = out / "runs" / ENV_ID / "ppo" / "s0" / "model.zip"
    before = model.stat().st_mtime_ns
    jobs = make_jobs(["ppo", "sac"], [ENV_ID], [0, 1], 256, 128, 2, quick=True)
    result = run_grid(jobs, out, backend="serial", progress=False, report=False)
    assert result["ran"] == [] and len(result["skipped"]) == 4
    assert model.stat().st_mtime_ns == before
    # other settings: the finished job is kept and reported stale, not rerun
    other = make_jobs(["ppo"], [ENV_ID], [0], 256, 64, 2, quick=True)
    result = run_grid(other, out, backend="serial", progress=False, report=False)
    assert result["ran"] == [] and result["stale"] == [f"{ENV_ID}/ppo/s0"]
    # a larger budget alone: skipped (continued only with extend=True), not stale
    longer = make_jobs(["ppo"], [ENV_ID], [0], 512, 128, 2, quick=True)
    result = run_grid(longer, out, backend="serial", progress=False, report=False)
    assert result["ran"] == [] and result["stale"] == [] and len(result["skipped"]) == 1


def test_extend_continues_a_finished_ppo_job(serial_grid: Path, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """``--extend`` continues a finished PPO job to a larger budget: its points so far are
    kept, the new ones follow, the segment is recorded, the same extension gives the same
    curve, and without ``--extend`` (or for SAC without its replay buffer) the job is
    skipped with a message."""
    from arm_env.train.grid import SEGMENT_SEED_STRIDE, main

    copies = []
    for name in ("a", "b"):
        out = tmp_path / name
        shutil.copytree(serial_grid, out)
        copies.append(out)
    base = ["--quick", "--backend", "serial", "--algos", "ppo", "--seeds", "0",
            "--no-progress"]
    capsys.readouterr()
    assert main([*base, "--out", str(copies[0]), "--timesteps", "512"]) == 0
    err = capsys.readouterr().err
    assert "finished with a smaller budget" in err and "--extend" in err
    assert _points(copies[0], "ppo", 0) == _points(serial_grid, "ppo", 0)  # untouched
    for out in copies:
        assert main([*base, "--out", str(out), "--timesteps", "512", "--extend"]) == 0
    first = _points(serial_grid, "ppo", 0)
    extended = _points(copies[0], "ppo", 0)
    assert extended[:len(first)] == first
    steps = [p["timesteps"] for p in extended]
    assert steps == sorted(set(steps)) and steps[-1] >= 512 > steps[len(first) - 1]
    assert extended == _points(copies[1], "ppo", 0)  # deterministic
    curve = json.loads((copies[0] / "runs" / ENV_ID / "ppo" / "s0" / "curve.json").read_text())
    assert curve["segments"] == [{"start": 0, "env_seed": 0},
                                 {"start": first[-1]["timesteps"],
                                  "env_seed": SEGMENT_SEED_STRIDE}]
    # the extended job is finished at its budget: a rerun skips it
    capsys.readouterr()
    assert main([*base, "--out", str(copies[0]), "--timesteps", "512", "--extend"]) == 0
    assert "0 jobs ran, 1 skipped" in capsys.readouterr().out
    # SAC without its replay buffer (a clone, or a job finished before it was kept): skipped
    (copies[1] / "runs" / ENV_ID / "sac" / "s0" / "replay_buffer.npz").unlink()
    sac = ["--quick", "--backend", "serial", "--algos", "sac", "--seeds", "0", "--no-progress",
           "--timesteps", "512", "--extend"]
    assert main([*sac, "--out", str(copies[1])]) == 0
    captured = capsys.readouterr()
    assert "without its replay buffer" in captured.err and "0 jobs ran" in captured.out


def test_extend_continues_sac_with_its_replay_buffer(serial_grid: Path, tmp_path: Path) -> None:
    """An off-policy job keeps its replay buffer (plain arrays) and ``--extend`` continues it
    with that buffer: the extended job's buffer holds the first segment's transitions
    unchanged followed by the new ones, and the same extension gives the same curve."""
    from arm_env.train.grid import main

    folder0 = serial_grid / "runs" / ENV_ID / "sac" / "s0"
    with np.load(folder0 / "replay_buffer.npz", allow_pickle=False) as data:
        first = {k: data[k] for k in data.files}
    curve0 = json.loads((folder0 / "curve.json").read_text())
    assert int(first["pos"]) == curve0["timesteps"] and not bool(first["full"])
    copies = []
    for name in ("a", "b"):
        out = tmp_path / name
        shutil.copytree(serial_grid, out)
        assert main(["--quick", "--backend", "serial", "--algos", "sac", "--seeds", "0",
                     "--no-progress", "--out", str(out), "--timesteps", "512",
                     "--extend"]) == 0
        copies.append(out)
    folder = copies[0] / "runs" / ENV_ID / "sac" / "s0"
    curve = json.loads((folder / "curve.json").read_text())
    assert curve["timesteps"] >= 512 and len(curve["segments"]) == 2
    with np.load(folder / "replay_buffer.npz", allow_pickle=False) as data:
        after = {k: data[k] for k in data.files}
    n0 = int(first["pos"])
    assert int(after["pos"]) == curve["timesteps"]
    for name in ("observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(after[name][:n0], first[name])
        assert np.any(after[name][n0:] != 0)  # the new segment's transitions follow
    assert _points(copies[0], "sac", 0)[:len(curve0["points"])] == _points(serial_grid, "sac", 0)
    assert _points(copies[0], "sac", 0) == _points(copies[1], "sac", 0)  # deterministic


def test_replay_buffer_file_round_trips_and_refuses_what_does_not_fit(tmp_path: Path) -> None:
    import gymnasium as gym
    from stable_baselines3.common.buffers import ReplayBuffer

    from arm_env.train.replay_store import load_replay_buffer, save_replay_buffer

    obs = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    rng = np.random.default_rng(0)
    buf = ReplayBuffer(8, obs, act, device="cpu")
    for i in range(11):  # wraps around: full, pos 3
        buf.add(rng.random(4, dtype=np.float32)[None], rng.random(4, dtype=np.float32)[None],
                rng.random(2, dtype=np.float32)[None], np.array([i]), np.array([i % 4 == 0]),
                [{}])
    path = save_replay_buffer(buf, tmp_path / "rb.npz")
    fresh = ReplayBuffer(8, obs, act, device="cpu")
    assert load_replay_buffer(fresh, path) == 8
    assert fresh.full and fresh.pos == buf.pos == 3
    for name in ("observations", "next_observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(buf, name))
    with pytest.raises(ValueError, match="8 rows, this one has 16"):
        load_replay_buffer(ReplayBuffer(16, obs, act, device="cpu"), path)
    wide = gym.spaces.Box(-1.0, 1.0, (5,), np.float32)
    with pytest.raises(ValueError, match="observations has shape"):
        load_replay_buffer(ReplayBuffer(8, wide, act, device="cpu"), path)
    with np.load(path) as data:
        bad = {k: data[k] for k in data.files}
    bad["rewards"] = bad["rewards"].copy()
    bad["rewards"][0] = np.nan
    np.savez(tmp_path / "nan.npz", **bad)
    with pytest.raises(ValueError, match="rewards holds non-finite"):
        load_replay_buffer(ReplayBuffer(8, obs, act, device="cpu"), tmp_path / "nan.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="missing"):
        load_replay_buffer(ReplayBuffer(8, obs, act, device="cpu"), tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable"):
        load_replay_buffer(ReplayBuffer(8, obs, act, device="cpu"), tmp_path / "junk.npz")


def test_grid_model_scores_the_same_through_sb3policy(serial_grid: Path) -> None:
    import gymnasium as gym

    import arm_env  # noqa: F401
    from arm_env.registration import RL_ACTION_BOUNDS
    from arm_env.train.grid import run_episode
    from arm_env.train.ppo import SB3Policy

    folder = serial_grid / "runs" / ENV_ID / "ppo" / "s0"
    policy = SB3Policy(folder)
    assert policy.algo == "PPO" and policy.observation == "goal"
    assert policy.control_dt == pytest.approx(0.01)
    assert policy.action_high == pytest.approx(RL_ACTION_BOUNDS["reach_point"])
    assert policy.vecnormalize_path == folder / "vecnormalize.pkl"
    curve = json.loads((folder / "curve.json").read_text())
    env = gym.make(ENV_ID)
    bound = RL_ACTION_BOUNDS["reach_point"]
    for i, seed in enumerate(curve["eval_seeds"]):
        ret, _ = run_episode(env, seed, lambda o: policy.predict(o)[0] / bound)
        j_ratio = -ret / curve["j_star"][i]
        assert j_ratio == pytest.approx(curve["points"][-1]["j_ratios"][i], rel=1e-6)


def test_sb3policy_reads_an_rl_zoo3_run_at_the_ids_settings(tmp_path: Path) -> None:
    """An rl-zoo3 run on an RL-ready id with no env_kwargs is scored at that id's dt,
    observation and action bound (not the 1000 N m/s fallback)."""
    import gymnasium as gym
    import yaml
    from stable_baselines3 import SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    import arm_env  # noqa: F401
    from arm_env.train.ppo import SB3Policy

    env_id = "ArmRod-ReachState-v0"
    run = tmp_path / "sac" / f"{env_id}_1"
    (run / env_id).mkdir(parents=True)
    SAC("MlpPolicy", gym.make(env_id), seed=0, learning_starts=0,
        policy_kwargs={"net_arch": [8]}).save(run / f"{env_id}.zip")
    VecNormalize(DummyVecEnv([lambda: gym.make(env_id)])).save(run / env_id / "vecnormalize.pkl")
    args = OrderedDict([("algo", "sac"), ("env", env_id), ("env_kwargs", None), ("seed", 0)])
    (run / env_id / "args.yml").write_text(yaml.dump(args))  # as rl-zoo3 writes it
    policy = SB3Policy(run)
    assert policy.algo == "SAC" and policy.observation == "goal"
    assert policy.control_dt == pytest.approx(0.01)
    np.testing.assert_allclose(policy.action_high, 500.0)  # ReachState's bound
    np.testing.assert_allclose(policy.action_low, -500.0)
    assert policy.vecnormalize_path == run / env_id / "vecnormalize.pkl"


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3", "tqc"])
def test_hyperparams_files_load_in_the_grid_and_build(algo: str) -> None:
    from arm_env.registration import RL_IDS
    from arm_env.train.zoo import build_model, load_hyperparams

    if algo == "tqc":
        pytest.importorskip("sb3_contrib")
    for env_id in RL_IDS.values():
        hp = load_hyperparams(algo, env_id)
        assert hp["n_timesteps"] >= 1e5 and hp["normalize"]
    model, venv = build_model(algo, ENV_ID, load_hyperparams(algo, ENV_ID), seed=0,
                              overrides={"buffer_size": 1000} if algo != "ppo" else {})
    assert type(model).__name__ == algo.upper()
    venv.close()


@pytest.mark.parametrize("algo,file,extra,written", [
    ("sac", "sac.yml", ["learning_starts:200", "buffer_size:1000"], "use_sde"),
    ("ppo", "shaped/ppo.yml", ["n_steps:32", "batch_size:32"], "TerminalCostShaping"),
    ("ppo", "kinematic/ppo.yml", ["n_steps:32", "batch_size:32"], "KinematicObservation"),
])
def test_rl_zoo3_loads_the_files_unchanged(tmp_path: Path, algo: str, file: str,
                                           extra: list[str], written: str) -> None:
    """The documented commands: rl-zoo3 reads train/hyperparams/sac.yml (and the shaped and
    kinematic PPO files, whose env_wrapper it imports itself) as they are and trains."""
    # not importorskip: importing rl_zoo3 patches Gymnasium's TimeLimit for the whole process
    # (rl_zoo3.gym_patches), which changes other tests' truncation flags
    if importlib.util.find_spec("rl_zoo3") is None:
        pytest.skip("rl_zoo3 is not installed")
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", algo, "--env", ENV_ID,
           "--gym-packages", "arm_env", "-conf", str(ROOT / "train/hyperparams" / file),
           "-n", "300", "-f", str(tmp_path), "--eval-freq", "-1", "--seed", "0",
           "--hyperparams", *extra]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = tmp_path / algo / f"{ENV_ID}_1"
    assert (run / f"{ENV_ID}.zip").is_file()
    assert (run / ENV_ID / "vecnormalize.pkl").is_file()
    assert written in (run / ENV_ID / "config.yml").read_text()
    if written == "KinematicObservation":  # scored behind the wrapper config.yml names
        import gymnasium as gym

        from arm_env.train.ppo import SB3Policy

        policy = SB3Policy(run)
        assert policy.observation_wrappers == ["arm_env.train.wrappers.KinematicObservation"]
        obs, _ = gym.make(ENV_ID).reset(seed=0)
        assert np.all(np.isfinite(policy.predict(obs)[0]))


def test_zoo_reader_refuses_what_it_would_have_to_evaluate(tmp_path: Path) -> None:
    from arm_env.train.zoo import load_hyperparams, normalize_kwargs

    bad = tmp_path / "sac.yml"
    bad.write_text(f"{ENV_ID}:\n  n_timesteps: 1000\n  policy_kwargs: \"dict(net_arch=[8])\"\n")
    with pytest.raises(ValueError, match="policy_kwargs as a YAML mapping"):
        load_hyperparams("sac", ENV_ID, bad)
    with pytest.raises(ValueError, match="no entry"):
        load_hyperparams("sac", "CartPole-v1", bad)
    assert normalize_kwargs("{'norm_obs': True, 'norm_reward': False}") == {
        "norm_obs": True, "norm_reward": False}
    with pytest.raises(ValueError, match="not a literal"):
        normalize_kwargs("dict(norm_obs=__import__('os').getpid())")


@pytest.mark.parametrize("argv", [
    ["--algos", "dqn"], ["--env-ids", "CartPole-v1"], ["--seeds", "0,0"], ["--seeds", "-1"],
    ["--workers", "0"], ["--timesteps", "0"], ["--eval-every", "x"], ["--algos", ""],
])
def test_cli_refuses_bad_numbers_and_names(argv: list[str], capsys: pytest.CaptureFixture
                                           ) -> None:
    from arm_env.train.grid import main

    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_grid_is_an_arm_rod_command() -> None:
    from arm_env.train.cli import COMMANDS

    assert COMMANDS["grid"][0] == "arm_env.train.grid"


def test_sb3_does_not_change_a_jobs_settings_and_old_job_files_still_match(
        serial_grid: Path, tmp_path: Path) -> None:
    """SB3's SAC writes ``use_sde`` into the ``policy_kwargs`` it is given: ``build_model``
    passes a copy, so a job's settings (and key) stay those of its file, and a job file
    written with the mutated mapping (before the copy) is the same job, not a stale one."""
    import copy

    from arm_env.train.grid import QUICK_OVERRIDES, job_status, make_jobs
    from arm_env.train.zoo import build_model, load_hyperparams

    hp = load_hyperparams("sac", ENV_ID)
    before = copy.deepcopy(hp)
    model, venv = build_model("sac", ENV_ID, hp, 0, {"buffer_size": 1000})
    assert model.policy_kwargs.get("use_sde") is True and hp == before
    venv.close()
    quick = copy.deepcopy(QUICK_OVERRIDES)
    out = tmp_path / "grid"
    shutil.copytree(serial_grid, out)
    job = make_jobs(["sac"], [ENV_ID], [0], 256, 128, 2, quick=True)[0]
    assert QUICK_OVERRIDES == quick  # the quick run did not change the module's overrides
    assert job_status(job, out) == "done"
    record_path = out / "runs" / ENV_ID / "sac" / "s0" / "job.json"
    record = json.loads(record_path.read_text())
    assert "use_sde" not in record["hyperparams"]["policy_kwargs"]
    record["hyperparams"]["policy_kwargs"]["use_sde"] = True  # as SB3 used to leave it
    record["key"] = "written-from-the-mutated-settings"
    record_path.write_text(json.dumps(record))
    assert job_status(job, out) == "done"
    longer = make_jobs(["sac"], [ENV_ID], [0], 512, 128, 2, quick=True)[0]
    assert job_status(longer, out) == "extend"


def test_report_names_the_committed_hyperparameter_folder_a_job_used() -> None:
    pytest.importorskip("yaml")
    from arm_env.train.grid import hyperparams_changes, hyperparams_folder
    from arm_env.train.zoo import HYPERPARAMS_DIR, load_hyperparams

    for sub in ("", "kinematic", "shaped"):
        folder = HYPERPARAMS_DIR / sub if sub else HYPERPARAMS_DIR
        hp = load_hyperparams("ppo", ENV_ID, folder / "ppo.yml")
        curve = {"algo": "ppo", "env_id": ENV_ID, "hyperparams": {**hp, "n_timesteps": 5}}
        assert hyperparams_folder(curve) == folder  # the budget aside
        assert bool(hyperparams_changes(curve)) == bool(sub)
    other = {"algo": "ppo", "env_id": ENV_ID,
             "hyperparams": {**load_hyperparams("ppo", ENV_ID), "gamma": 0.5}}
    assert hyperparams_folder(other) is None and hyperparams_changes(other) == {"gamma": 0.5}


def test_linear_schedule_stops_at_zero_when_the_last_rollout_overshoots_the_budget() -> None:
    from arm_env.train.grid import make_jobs
    from arm_env.train.zoo import build_model

    job = make_jobs(["ppo"], [ENV_ID], [0], 200, 100, 2, quick=True)[0]
    hp = {**job.hyperparams, "learning_rate": "lin_3e-4"}
    model, _ = build_model("ppo", ENV_ID, hp, 0)
    rollout = hp["n_envs"] * hp["n_steps"]
    assert 200 % rollout, "the budget must not be a multiple of the rollout for this check"
    model.learn(total_timesteps=200)
    assert model.num_timesteps > 200  # whole rollouts: the last one overshoots
    assert model._current_progress_remaining < 0
    assert model.lr_schedule(model._current_progress_remaining) == 0.0
    assert model.policy.optimizer.param_groups[0]["lr"] == 0.0  # rl-zoo3's would be < 0
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)
    assert model.lr_schedule(0.5) == pytest.approx(1.5e-4)
