"""Imitation (train/dagger.py, train/labeller.py): the labeller's labels, DAgger's data, the
quick run end to end and the saved models through the leaderboard's loader."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from arm_env.baselines.expert import solve_expert
from arm_env.params import ArmParams
from arm_env.train import dagger
from arm_env.train.labeller import Labeller

PARAMS = ArmParams(dt=1e-2, horizon=1.0)
ENV = {"dt": PARAMS.dt, "horizon": PARAMS.horizon}  # a suite's env settings


@pytest.fixture(scope="module")
def plan() -> dagger.Plan:
    task = dagger.training_tasks("reach_point", 1, PARAMS)[0]
    sol = solve_expert(task, PARAMS, search="standard")
    return dagger.Plan(task, sol.controls, sol.states, sol.gains, float(sol.cost), sol.time_s)


def test_label_on_the_plan_is_the_plans_control(plan: dagger.Plan) -> None:
    lab = Labeller(plan.task, PARAMS, plan.solution(PARAMS), bound=150.0)
    for k in (0, 1, 2):  # the principle of optimality: re-solving on the plan keeps it
        label = lab.label(plan.states[k], k)
        assert label.ok
        np.testing.assert_allclose(label.action, plan.controls[k], rtol=1e-4, atol=1e-3)
    assert lab.solves == 3


def test_labels_far_from_the_plan_are_sane_and_bad_states_refused(plan: dagger.Plan) -> None:
    lab = Labeller(plan.task, PARAMS, plan.solution(PARAMS), bound=150.0)
    k = 40
    x = plan.states[k].copy()
    x[3:6] += 8.0  # 8 rad/s off on every joint: the linear law asks beyond the bound
    linear = plan.controls[k] + plan.gains[k] @ (x - plan.states[k])
    assert np.abs(linear).max() > 150.0
    label = lab.label(x, k)
    assert label.ok and np.all(np.isfinite(label.action)) and np.isfinite(label.cost)
    assert np.abs(label.action).max() <= 150.0 and label.clipped and lab.clipped == 1
    # from the re-solved state the next label warm-starts from the new plan
    nxt = lab.label(x + 0.01, k + 1)
    assert nxt.ok and lab.solves == 2
    assert not lab.label(np.full(9, np.nan), k + 2).ok
    assert lab.refused == 1
    with pytest.raises(ValueError, match="step k"):
        lab.label(x, PARAMS.n_steps)


def test_dagger_collection_labels_every_visited_state(plan: dagger.Plan) -> None:
    n = PARAMS.n_steps
    calls = []

    def act(obs: np.ndarray, k: int, label: np.ndarray) -> np.ndarray:
        calls.append(k)
        return label + 5.0  # off the plan: the labeller re-solves from every visited state

    obs, labels, gains, solves, refused = dagger.collect(plan, PARAMS, {"max_iter": 20}, 150.0,
                                                         act)
    assert obs.shape == (n, 17) and labels.shape == (n, 3) and gains.shape == (n, 3, 9)
    assert solves == n and refused == 0 and calls == list(range(n))
    assert np.all(np.isfinite(labels)) and np.abs(labels).max() <= 150.0
    np.testing.assert_allclose(obs[:, 9], np.arange(n) / n)
    data, _, _ = dagger.plan_data([plan], PARAMS)
    grown = np.concatenate([data, obs])
    assert len(grown) == len(data) + n


def test_dagger_rollout_holds_a_gated_learners_mode(plan: dagger.Plan) -> None:
    """The learner's mode is picked at step 0 and passed back at every later step (a gated
    policy re-gated on every observation would switch modes mid-episode)."""
    calls = []

    class Gated:
        def predict(self, obs, state=None, episode_start=None):
            calls.append((state, bool(np.asarray(episode_start).reshape(-1)[0])))
            return np.zeros(3), (np.array([3]) if state is None or calls[-1][1] else state)

    job = dagger.LabelJob(plan, PARAMS, {"max_iter": 20}, 150.0, "mdagger", (0, 5, 1, 0),
                          policy=Gated(), beta=1.0)
    obs = dagger.label_episode(job)[0]
    assert len(calls) == len(obs) == PARAMS.n_steps
    assert calls[0] == (None, True)
    assert all(st is not None and int(st[0]) == 3 and not start for st, start in calls[1:])


def test_quick_run_writes_models_the_leaderboard_loads(tmp_path, monkeypatch) -> None:
    from arm_env.train.cli import COMMANDS
    from arm_env.train.policies import entry_from_spec

    assert COMMANDS["dagger"][0] == "arm_env.train.dagger"
    out = tmp_path / "dagger"
    rc = dagger.main(["--quick", "--no-progress", "--out", str(out), "--cache",
                      str(tmp_path / "plans")])
    assert rc == 0
    summary = json.loads((out / "reach_point.json").read_text())
    recs = summary["records"]
    assert {r["method"] for r in recs} == set(dagger.METHODS)
    rounds = [r for r in recs if r["method"] == "bcs" and r["demos"] == 2] + \
        [r for r in recs if r["method"] == "dagger"]
    assert [r.get("round") for r in rounds] == [None, 1, 2]
    # DAgger's data grows by the labelled states, and every label is counted
    assert all(b["transitions"] > a["transitions"] for a, b in zip(rounds, rounds[1:]))
    assert rounds[-1]["expert_labels"] > 0
    suite, episodes = dagger.suite_instances(dagger.ImitationConfig.quick())
    j_star = np.array([ep["optimal_cost"] for ep in episodes])
    for r in recs:
        assert len(r["ratios"]) == 2 and r["median_ratio"] > 0
        # each episode's cost J is kept beside its ratio J / J*
        np.testing.assert_allclose(np.array(r["costs"]) / j_star, r["ratios"], rtol=1e-12)
    entry = entry_from_spec("dagger", str(tmp_path / "dagger" / "reach_point" /
                                          "dagger-r2-s0.pt"))
    assert entry.observation == "goal" and entry.control_dt == pytest.approx(0.01)
    action, _ = entry.make(None).predict(np.zeros(17))
    assert action.shape == (3,) and np.all(np.isfinite(action))
    assert np.abs(action).max() <= 150.0
    # the mode-gated learner: its modes cover its plans, and its saved model (with the gate)
    # scores through the leaderboard's loader exactly what the run recorded
    gated_recs = [r for r in recs if r["method"] == "mbcs"]
    assert [r["demos"] for r in gated_recs] == [2, 4]
    assert all(sum(r["mode_sizes"]) == r["demos"] == r["expert_plans"] for r in gated_recs)
    gated = entry_from_spec("mbcs", str(out / "reach_point" / "mbcs-4-s0.pt")).make(None)
    assert gated.gate is not None and gated.gate.n_modes == gated_recs[-1]["modes"] == 2
    again = dagger.evaluate_policy(gated, suite, episodes,
                                   dagger.references_for(suite, episodes))
    assert again["ratios"] == gated_recs[-1]["ratios"]
    # mode-gated DAgger: rounds from mbcs on init_demos plans, its data grown by the labelled
    # states (with their plan's mode), the refit gate saved with the model
    md = [r for r in recs if r["method"] == "mdagger"]
    assert [r["round"] for r in md] == [1, 2]
    start = [r for r in gated_recs if r["demos"] == dagger.QUICK["init_demos"]][0]
    assert start["transitions"] < md[0]["transitions"] < md[1]["transitions"]
    assert 0 < md[0]["expert_labels"] < md[1]["expert_labels"]
    mdag = entry_from_spec("mdagger", str(out / "reach_point" / "mdagger-r2-s0.pt")).make(None)
    assert mdag.gate is not None and mdag.gate.n_modes == md[-1]["modes"]
    again = dagger.evaluate_policy(mdag, suite, episodes,
                                   dagger.references_for(suite, episodes))
    assert again["ratios"] == md[-1]["ratios"]
    # the cached plans load without a solve, each array of the cache read once (reading it
    # per plan held a full copy per plan: 21 GB for 1000 plans)
    from collections import Counter

    from arm_env.params import ArmParams

    reads: Counter = Counter()
    npz_getitem = np.lib.npyio.NpzFile.__getitem__

    def counted(self, key):
        reads[key] += 1
        return npz_getitem(self, key)

    def no_solve(*args, **kwargs):
        raise AssertionError("a cached plan was solved again")

    monkeypatch.setattr(np.lib.npyio.NpzFile, "__getitem__", counted)
    monkeypatch.setattr(dagger, "solve_plan", no_solve)
    plans = dagger.expert_plans("reach_point", dagger.QUICK["pool"],
                                ArmParams(dt=0.01, horizon=1.0), tmp_path / "plans",
                                progress=False)
    assert len(plans) == dagger.QUICK["pool"] and reads["gains"] == 1
    assert max(reads.values()) == 1


def test_expert_plans_start_one_ray_session_for_every_chunk(tmp_path, monkeypatch) -> None:
    """``expert_plans(backend="ray")`` solves its missing plans a chunk at a time inside one
    Ray session (started per chunk, each chunk paid ~14 s of start-up); the serial backend
    starts none. Ray itself is faked: the test checks the sessions, not Ray."""
    import contextlib

    from arm_env.params import ArmParams
    from arm_env.train import parallel

    events: list[str] = []

    @contextlib.contextmanager
    def session(workers, address=None):
        events.append("start")
        yield None

    def jobs(fn, items, backend="serial", workers=2, address=None):
        events.append(f"chunk {len(items)} {backend}")
        return [fn(item) for item in items]

    def fake_solve(job):
        task, params = job
        n = params.n_steps
        return dagger.Plan(task, np.zeros((n, 3)), np.zeros((n + 1, 9)), np.zeros((n, 3, 9)),
                           1.0, 0.0)

    monkeypatch.setattr(parallel, "ray_session", session)
    monkeypatch.setattr(parallel, "map_jobs", jobs)
    monkeypatch.setattr(dagger, "solve_plan", fake_solve)
    params = ArmParams(dt=0.01, horizon=1.0)
    plans = dagger.expert_plans("reach_point", 25, params, tmp_path / "a", progress=False,
                                backend="ray", workers=2)
    assert len(plans) == 25
    assert events == ["start", "chunk 10 ray", "chunk 10 ray", "chunk 5 ray"]
    events.clear()
    dagger.expert_plans("reach_point", 12, params, tmp_path / "b", progress=False)
    assert events == ["chunk 10 serial", "chunk 2 serial"]
    events.clear()  # all cached: nothing to solve, no session
    dagger.expert_plans("reach_point", 12, params, tmp_path / "b", progress=False,
                        backend="ray")
    assert events == []


def test_ray_labelling_gives_the_serial_records(tmp_path) -> None:
    """The expert plans and DAgger's and DART's labelled episodes run as independent Ray jobs
    (2 workers) give the same plans, data, labels and models as in this process (each
    episode draws from its own stream)."""
    pytest.importorskip("ray")
    out = {}
    for backend in ("serial", "ray"):
        folder = tmp_path / backend
        argv = ["--quick", "--no-progress", "--methods", "dagger", "dart", "--out",
                str(folder), "--cache", str(folder / "plans"), "--backend", backend,
                "--workers", "2"]
        assert dagger.main(argv) == 0
        recs = json.loads((folder / "reach_point.json").read_text())["records"]
        out[backend] = [{k: r[k] for k in ("method", "round", "transitions", "expert_labels",
                                           "refused", "ratios") if k in r} for r in recs]
        assert json.loads((folder / "reach_point.json").read_text())["config"]["backend"] \
            == backend
    assert out["serial"] == out["ray"]
    plans = [np.load(tmp_path / b / "plans" / "reach_point-dt0.01.npz") for b in ("serial", "ray")]
    for key in ("controls", "states", "gains", "cost"):
        np.testing.assert_array_equal(plans[0][key], plans[1][key])
    assert any(r["method"] == "dart" and r["expert_labels"] > 0 for r in out["ray"])
    job = dagger.LabelJob(None, PARAMS, {}, 150.0, "other", (0,))
    with pytest.raises(ValueError, match="labelling mode"):
        dagger.label_episode(job)


@pytest.mark.parametrize("argv, what", [
    (["--rounds", "-1"], "rounds"), (["--beta-decay", "1.5"], "beta-decay"),
    (["--lr", "nan"], "lr"), (["--steps", "x"], "steps"),
])
def test_bad_numbers_are_refused_with_a_clear_error(argv, what, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        dagger.main(argv + ["--quick"])
    assert exc.value.code == 2
    assert what in capsys.readouterr().err


def test_config_checks() -> None:
    with pytest.raises(ValueError, match="demos"):
        dagger.ImitationConfig(demos=(300,), pool=200).validate()
    with pytest.raises(ValueError, match="unknown task"):
        dagger.ImitationConfig(task="nope").validate()
    with pytest.raises(ValueError, match="backend"):
        dagger.ImitationConfig(backend="dask").validate()
    with pytest.raises(ValueError, match="workers"):
        dagger.ImitationConfig(workers=0).validate()
    assert dagger.main(["--quick", "--task", "nope", "--no-progress"]) == 2


def _summary(task: str, models: dict[str, float], methods: list[str]) -> dict:
    return {"task": task, "suite": "train/eval_suite_v3.json", "config": {"methods": methods},
            "eval_episodes": 2, "expert_plan_solve_s": 1.0, "plan_wall_s": 1.0, "wall_s": 5.0,
            "records": [{"method": m.split("/")[-1].rsplit("-", 2)[0], "seed": 0, "model": m,
                         "median_ratio": r} for m, r in models.items()]}


def test_a_rerun_with_the_same_tag_merges_into_the_record(tmp_path) -> None:
    path = tmp_path / "reach_point-x.json"
    assert dagger.merge_record(path, first := _summary(
        "reach_point", {"m/bcs-x-400-s0.pt": 1.2, "m/bcs-x-1000-s0.pt": 1.1}, ["bcs"])) is first
    path.write_text(json.dumps(first))
    merged = dagger.merge_record(path, _summary(
        "reach_point", {"m/bcs-x-1000-s0.pt": 1.05, "m/dagger-x-r1-s0.pt": 1.3}, ["dagger"]))
    got = {r["model"]: r["median_ratio"] for r in merged["records"]}
    # the first run's 400-plan model stays, the retrained 1000-plan model is replaced
    assert got == {"m/bcs-x-400-s0.pt": 1.2, "m/bcs-x-1000-s0.pt": 1.05,
                   "m/dagger-x-r1-s0.pt": 1.3}
    assert merged["config"] == {"methods": ["bcs"]} and merged["wall_s"] == 5.0
    assert [r["config"]["methods"] for r in merged["later_runs"]] == [["dagger"]]
    assert merged["later_runs"][0]["models"] == ["m/bcs-x-1000-s0.pt", "m/dagger-x-r1-s0.pt"]
    path.write_text(json.dumps(merged))  # a third run appends its settings
    third = dagger.merge_record(path, _summary("reach_point", {}, ["bc"]))
    assert len(third["later_runs"]) == 2 and len(third["records"]) == 3


def test_a_rerun_refuses_a_foreign_record_before_training(tmp_path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "obstacle-x.json").write_text(json.dumps(_summary("reach_point", {}, ["bc"])))
    with pytest.raises(ValueError, match="its task is 'reach_point'.*another --out or --tag"):
        dagger.run(dagger.ImitationConfig.quick(task="obstacle", tag="x", out=str(out),
                                                cache=str(tmp_path / "plans"),
                                                progress=False))
    assert not (tmp_path / "plans").exists()  # refused before any expert plan
    (out / "obstacle-y.json").write_text("{not json")
    with pytest.raises(ValueError, match="obstacle-y.json: not a readable run record"):
        dagger.run(dagger.ImitationConfig.quick(task="obstacle", tag="y", out=str(out),
                                                cache=str(tmp_path / "plans"),
                                                progress=False))


def test_gate_relabel_fits_the_gate_to_the_policys_own_best_mode(tmp_path) -> None:
    """``--gate-relabel``: every training instance is run with each mode forced, and the
    saved model's gate picks, on those instances, the mode of the lowest cost."""
    from arm_env.params import ArmParams
    from arm_env.train.bc import BCPolicy

    out = tmp_path / "dagger"
    rc = dagger.main(["--quick", "--no-progress", "--methods", "mbcs", "--gate-relabel",
                      "--tag", "g", "--out", str(out), "--cache", str(tmp_path / "plans")])
    assert rc == 0
    recs = json.loads((out / "reach_point-g.json").read_text())["records"]
    assert [r["demos"] for r in recs] == [2, 4]
    rec = recs[-1]
    assert rec["gate_rollouts"] == rec["demos"] * rec["modes"] == 8
    assert 0 <= rec["gate_agree"] <= rec["demos"] and rec["gate_relabel_s"] > 0
    policy = BCPolicy.load(out / "reach_point" / "mbcs-g-4-s0.pt")
    params = ArmParams(dt=0.01, horizon=1.0)
    plans = dagger.expert_plans("reach_point", 4, params, tmp_path / "plans", progress=False)
    suite, _ = dagger.suite_instances(dagger.ImitationConfig.quick())
    costs = dagger.forced_mode_costs(policy, [p.task for p in plans], suite["env"])
    assert costs.shape == (4, 2) and np.all(np.isfinite(costs)) and np.all(costs > 0)
    first = dagger.first_observations(plans, params.n_steps)
    np.testing.assert_array_equal(policy.gate.modes(first), costs.argmin(1))
    with pytest.raises(ValueError, match="mode-gated"):
        dagger.forced_mode_costs(SimpleNamespace(gate=None), [], suite["env"])


def test_a_stopped_relabelling_keeps_its_fit_for_the_rerun(tmp_path, monkeypatch) -> None:
    """``--gate-relabel``: the fit is saved before the (long) relabelling; a run stopped there
    leaves it, the rerun with the same settings relabels that fit instead of fitting again
    (recorded as ``fit_reused``) and removes it; other settings fit again."""
    from arm_env.train.bc import BCPolicy

    out, cache = tmp_path / "dagger", str(tmp_path / "plans")
    argv = ["--quick", "--no-progress", "--methods", "mbcs", "--gate-relabel", "--tag", "k",
            "--out", str(out), "--cache", cache, "--demos", "4"]

    def stop(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(dagger, "relabel_gate", stop)
        with pytest.raises(KeyboardInterrupt):
            dagger.main(argv)
    kept = out / "reach_point" / "mbcs-k-4-s0.fit.pt"
    fitted = BCPolicy.load(kept)
    assert fitted.meta["fit_settings"]["demos"] == 4 and fitted.meta["fit_wall_s"] > 0

    calls = []

    def no_fit(*args, **kwargs):
        calls.append(1)
        raise AssertionError("fitted again")

    with monkeypatch.context() as m:
        m.setattr(dagger, "fit", no_fit)
        assert dagger.main(argv) == 0
    assert not calls and not kept.exists()
    rec = json.loads((out / "reach_point-k.json").read_text())["records"][-1]
    assert rec["fit_reused"].endswith("mbcs-k-4-s0.fit.pt") and rec["gate_rollouts"] == 8
    model = BCPolicy.load(out / "reach_point" / "mbcs-k-4-s0.pt")
    for a, b in zip(model.net.state_dict().values(), fitted.net.state_dict().values()):
        assert torch_equal(a, b)

    settings = dagger._jsonable_settings({"dt": 0.01, "demos": 4})
    assert dagger.load_fit(out / "absent.pt", settings) is None
    fitted.save(kept)
    assert dagger.load_fit(kept, settings) is None  # made with other settings: refit


def torch_equal(a, b) -> bool:
    import torch

    return bool(torch.equal(a, b))


def test_final_weight_fits_the_last_steps_labels_closer() -> None:
    """``final_weight`` weighs the samples of the last step (phase ``(N - 1) / N``) in the
    action loss: on labels a small network cannot fit everywhere (noise), the last step's
    are fitted closer with a large weight than without, and the weight is recorded."""
    rng = np.random.default_rng(0)
    n_steps = 100
    obs = rng.normal(size=(400, 17)).astype(np.float32)
    obs[:, 9] = rng.integers(0, n_steps, size=400) / n_steps
    obs[:40, 9] = (n_steps - 1) / n_steps
    act = rng.normal(size=(400, 3)).astype(np.float32)
    last = np.rint(obs[:, 9] * n_steps) == n_steps - 1
    errors = {}
    for weight in (1.0, 1000.0):
        cfg = dagger.ImitationConfig(hidden=(32, 32), steps=1000, batch_size=128,
                                     final_weight=weight).validate()
        policy = dagger.fit(obs, act, cfg, seed=0, bound=1e3, meta={"dt": 1e-2})
        pred, _ = policy.predict(obs)
        errors[weight] = float(np.mean((pred[last] - act[last]) ** 2))
        assert policy.meta["final_weight"] == weight
    assert errors[1000.0] < 0.5 * errors[1.0]
    with pytest.raises(ValueError, match="final_weight"):
        dagger.ImitationConfig(final_weight=0.0).validate()
    with pytest.raises(ValueError, match="final_weight"):
        dagger.ImitationConfig(final_weight=float("nan")).validate()


def test_final_steps_extends_the_weight_to_the_last_steps() -> None:
    """``final_steps = M`` weighs the samples of the last ``M`` steps: with noise labels on
    the last ten steps, ``final_steps = 10`` fits those closer than ``final_steps = 1``
    (which weighs the last step alone), and the setting is recorded and checked."""
    rng = np.random.default_rng(1)
    n_steps = 100
    obs = rng.normal(size=(600, 17)).astype(np.float32)
    obs[:, 9] = rng.integers(0, n_steps - 10, size=600) / n_steps
    obs[:100, 9] = rng.integers(n_steps - 10, n_steps - 1, size=100) / n_steps  # 90..98
    act = rng.normal(size=(600, 3)).astype(np.float32)
    late = slice(0, 100)
    errors = {}
    for m in (1, 10):
        cfg = dagger.ImitationConfig(hidden=(64, 64), steps=1500, batch_size=128,
                                     final_weight=1000.0, final_steps=m).validate()
        policy = dagger.fit(obs, act, cfg, seed=0, bound=1e3, meta={"dt": 1e-2})
        pred, _ = policy.predict(obs)
        errors[m] = float(np.mean((pred[late] - act[late]) ** 2))
        assert policy.meta["final_steps"] == m
    assert errors[10] < 0.5 * errors[1]
    for bad in (0, 1.5, True):
        with pytest.raises(ValueError, match="final_steps"):
            dagger.ImitationConfig(final_steps=bad).validate()


def test_time_to_go_features_are_saved_and_reloaded(tmp_path) -> None:
    """``features="time_to_go"``: the network reads ``1 / t`` and ``log t / log N`` of the
    steps left beside the observation (here behind a mode one-hot, 20 inputs); the saved
    file reloads to the same actions, and a spec without a valid horizon is refused."""
    from arm_env.train.bc import BCPolicy
    from arm_env.train.features import check_features, time_to_go_features

    torch = pytest.importorskip("torch")
    phase = torch.tensor([[0.0], [0.5], [0.99]])
    obs = torch.zeros((3, 17))
    obs[:, 9:10] = phase
    f = time_to_go_features(obs, 100).numpy()
    np.testing.assert_allclose(f[:, 0], [0.01, 0.02, 1.0], rtol=1e-5)
    np.testing.assert_allclose(f[:, 1], [1.0, np.log(50) / np.log(100), 0.0], atol=1e-6)
    rng = np.random.default_rng(2)
    x = rng.normal(size=(300, 20)).astype(np.float32)
    x[:, 9] = rng.integers(0, 100, size=300) / 100
    act = rng.normal(size=(300, 3)).astype(np.float32)
    cfg = dagger.ImitationConfig(hidden=(16,), steps=50, batch_size=64,
                                 features="time_to_go").validate()
    policy = dagger.fit(x, act, cfg, seed=0, bound=1e3, meta={"dt": 1e-2})
    assert policy.meta["features"] == {"kind": "time_to_go", "n_steps": 100}
    path = tmp_path / "m.pt"
    policy.save(path)
    again = BCPolicy.load(path)
    np.testing.assert_array_equal(again.predict(x)[0], policy.predict(x)[0])
    for spec in ({"kind": "time_to_go"}, {"kind": "time_to_go", "n_steps": 0},
                 {"kind": "time_to_go", "n_steps": 1.5}, {"kind": "other"}):
        with pytest.raises(ValueError, match="features"):
            check_features(spec)
    with pytest.raises(ValueError, match="features"):
        dagger.ImitationConfig(features="time").validate()


def test_terminal_features_predict_the_miss_and_are_saved_and_reloaded(tmp_path) -> None:
    """``features="terminal"``: the time-to-go pair, then the gripper's miss at the horizon's
    end if the joint rates were held (the gripper (2.1) of ``theta + dtheta t dt`` against the
    goal point, its velocity against the goal velocity), over ``T`` and ``T^2``; torch and
    numpy agree, a fit behind a mode one-hot reloads to the same actions, and bad specs (and
    ``reach_state``, whose goal is a state) are refused."""
    from arm_env.dynamics import gripper_position, gripper_velocity
    from arm_env.params import ArmParams
    from arm_env.train.bc import BCPolicy
    from arm_env.train.features import check_features, terminal_features

    torch = pytest.importorskip("torch")
    params = ArmParams(dt=1e-2)
    rng = np.random.default_rng(3)
    obs = rng.normal(size=(40, 17))
    obs[:, 9] = rng.integers(0, 100, size=40) / 100
    f = terminal_features(obs, np.asarray(params.lengths), 100, 1e-2)
    assert f.shape == (40, 14)
    t = 100 * (1 - obs[:, 9:10])
    np.testing.assert_allclose(f[:, 0:1], 1 / t)
    big_t = t * 1e-2
    ahead = obs[:, :9].copy()
    ahead[:, :3] += obs[:, 3:6] * big_t
    miss = np.concatenate((obs[:, 10:12] - gripper_position(params, ahead),
                           obs[:, 12:14] - gripper_velocity(params, ahead)), -1)
    np.testing.assert_allclose(f[:, 2:6], miss, atol=1e-12)
    np.testing.assert_allclose(f[:, 6:10], miss / big_t, atol=1e-9)
    np.testing.assert_allclose(f[:, 10:14], miss / big_t ** 2, atol=1e-6)
    ft = terminal_features(torch.as_tensor(obs), torch.tensor(params.lengths, dtype=torch.float64),
                           100, 1e-2)
    np.testing.assert_allclose(ft.numpy(), f, rtol=1e-9, atol=1e-9)
    x = np.concatenate((obs, np.eye(3)[rng.integers(0, 3, size=40)]), 1).astype(np.float32)
    act = rng.normal(size=(40, 3)).astype(np.float32)
    cfg = dagger.ImitationConfig(hidden=(16,), steps=30, batch_size=16,
                                 features="terminal").validate()
    gains = rng.normal(size=(40, 3, 9))
    policy = dagger.fit(x, act, cfg, seed=0, bound=1e3, meta={"dt": 1e-2}, gains=gains)
    assert policy.meta["features"] == {"kind": "terminal", "lengths": list(params.lengths),
                                       "n_steps": 100, "dt": 1e-2}
    path = tmp_path / "m.pt"
    policy.save(path)
    np.testing.assert_array_equal(BCPolicy.load(path).predict(x)[0], policy.predict(x)[0])
    good = {"kind": "terminal", "lengths": [0.7, 0.7, 1.6], "n_steps": 100, "dt": 0.01}
    assert check_features(good) == good
    for bad in ({"dt": 0.0}, {"dt": float("nan")}, {"n_steps": 0}, {"lengths": [1, 2]}):
        with pytest.raises(ValueError, match="features"):
            check_features({**good, **bad})
    with pytest.raises(ValueError, match="point goal"):
        dagger.ImitationConfig(task="reach_state", features="terminal").validate()


def test_terminal_accel_features_hold_the_dynamics_acceleration(tmp_path) -> None:
    """``features="terminal_accel"``: the ``terminal`` features, the angular acceleration of
    the arm's own dynamics (2.4), and the miss with that acceleration held over the time
    left (the gripper (2.1) of ``theta + dtheta T + ddtheta T^2 / 2`` moving at ``dtheta +
    ddtheta T``); torch and numpy agree, a Sobolev fit (``torch.func`` through the dynamics)
    behind a mode one-hot reloads to the same actions, and bad constants are refused."""
    from arm_env.dynamics import angular_acceleration, gripper_position, gripper_velocity
    from arm_env.params import ArmParams
    from arm_env.train.bc import BCPolicy
    from arm_env.train.features import check_features, terminal_accel_features, terminal_features

    torch = pytest.importorskip("torch")
    params = ArmParams(dt=1e-2)
    k = [float(v) for v in params.constants]
    rng = np.random.default_rng(4)
    obs = rng.normal(size=(40, 17)) * np.r_[np.ones(6), 5 * np.ones(3), np.ones(8)]
    obs[:, 9] = rng.integers(0, 100, size=40) / 100
    f = terminal_accel_features(obs, k, 100, 1e-2)
    assert f.shape == (40, 29)
    np.testing.assert_array_equal(f[:, :14], terminal_features(obs, np.asarray(params.lengths),
                                                               100, 1e-2))
    accel = angular_acceleration(params, obs[:, :9])
    np.testing.assert_allclose(f[:, 14:17], accel, rtol=1e-12, atol=1e-12)
    big_t = 1e-2 * 100 * (1 - obs[:, 9:10])
    ahead = obs[:, :9].copy()
    ahead[:, :3] += obs[:, 3:6] * big_t + 0.5 * accel * big_t ** 2
    ahead[:, 3:6] += accel * big_t
    miss = np.concatenate((obs[:, 10:12] - gripper_position(params, ahead),
                           obs[:, 12:14] - gripper_velocity(params, ahead)), -1)
    np.testing.assert_allclose(f[:, 17:21], miss, atol=1e-10)
    np.testing.assert_allclose(f[:, 21:25], miss / big_t, atol=1e-8)
    np.testing.assert_allclose(f[:, 25:29], miss / big_t ** 2, atol=1e-6)
    ft = terminal_accel_features(torch.as_tensor(obs), k, 100, 1e-2)
    np.testing.assert_allclose(ft.numpy(), f, rtol=1e-9, atol=1e-9)
    x = np.concatenate((obs, np.eye(3)[rng.integers(0, 3, size=40)]), 1).astype(np.float32)
    act = rng.normal(size=(40, 3)).astype(np.float32)
    cfg = dagger.ImitationConfig(hidden=(16,), steps=30, batch_size=16,
                                 features="terminal_accel").validate()
    policy = dagger.fit(x, act, cfg, seed=0, bound=1e3, meta={"dt": 1e-2},
                        gains=rng.normal(size=(40, 3, 9)))
    assert policy.meta["features"] == {"kind": "terminal_accel", "constants": k,
                                       "n_steps": 100, "dt": 1e-2}
    path = tmp_path / "m.pt"
    policy.save(path)
    np.testing.assert_array_equal(BCPolicy.load(path).predict(x)[0], policy.predict(x)[0])
    good = {"kind": "terminal_accel", "constants": k, "n_steps": 100, "dt": 0.01}
    assert check_features(good) == good
    for bad in ({"constants": k[:11]}, {"constants": [float("nan")] + k[1:]},
                {"constants": k[:3] + [-1.0] + k[4:]}, {"constants": None}, {"dt": -1}):
        with pytest.raises(ValueError, match="features"):
            check_features({**good, **bad})
    with pytest.raises(ValueError, match="point goal"):
        dagger.ImitationConfig(task="reach_state", features="terminal_accel").validate()


def test_angular_acceleration_xp_is_the_models_in_numpy_and_torch() -> None:
    """The array-generic acceleration (2.4) equals the numpy model's bit for bit, and in
    torch its Jacobian (``torch.func.jacrev``) is the model's analytic one."""
    from arm_env.dynamics import (
        acceleration_jacobians,
        angular_acceleration,
        angular_acceleration_xp,
    )
    from arm_env.params import ArmParams

    torch = pytest.importorskip("torch")
    params = ArmParams()
    x = np.random.default_rng(5).normal(size=(30, 9)) * np.r_[np.ones(3), 2 * np.ones(3),
                                                               5 * np.ones(3)]
    np.testing.assert_array_equal(angular_acceleration_xp(x, params.constants, np),
                                  angular_acceleration(params, x))
    xt = torch.as_tensor(x)
    np.testing.assert_array_equal(angular_acceleration_xp(xt, params.constants, torch).numpy(),
                                  angular_acceleration(params, x))
    jac = torch.func.vmap(torch.func.jacrev(
        lambda v: angular_acceleration_xp(v, params.constants, torch)))(xt)
    np.testing.assert_allclose(jac.numpy(), acceleration_jacobians(params, x[None])[0],
                               rtol=1e-10, atol=1e-10)


class _PlanReplay:
    """A stand-in for a mode-gated learner that replays one plan's controls (with an
    optional offset from step ``kick`` on); its gate puts every episode in mode 1 of 2."""

    def __init__(self, plan, kick: int = 10**9, offset: float = 0.0) -> None:
        from arm_env.train.modes import ModeGate

        self.plan, self.kick, self.offset = plan, kick, offset
        self.gate = SimpleNamespace(n_modes=2,
                                    one_hot=lambda m: ModeGate.one_hot(self.gate, m),
                                    modes=lambda obs: np.ones(len(obs), dtype=np.int64))

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        k = int(round(float(obs[9]) * PARAMS.n_steps))
        u = self.plan.controls[k] + (self.offset if k >= self.kick else 0.0)
        return u.astype(np.float32), np.ones(1, dtype=np.int64)


def test_late_labels_are_the_plans_on_the_plan_and_correct_the_learner_off_it(plan) -> None:
    """``late_labels``: a learner on the expert's plan gets the plan's own controls as labels
    from the start step on (the principle of optimality), with the plan's state in the
    observation and the one-hot of the mode that drove; a learner pushed off the plan (its
    actions offset by +20 from step 60 on) gets labels that push the other way, within the
    bound."""
    n = PARAMS.n_steps
    obs, act, gains, info = dagger.late_labels(_PlanReplay(plan), [plan], PARAMS, ENV, 150.0, 90)
    assert info["late_labels"] == len(obs) == 10 and info["late_unlabelled"] == 0
    np.testing.assert_allclose(act, plan.controls[90:], rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(obs[:, :9], plan.states[90:n], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(obs[:, 9], np.arange(90, n) / n)
    np.testing.assert_array_equal(obs[:, -2:], np.tile([0.0, 1.0], (10, 1)))
    assert gains.shape == (10, 3, 9) and np.all(np.isfinite(gains))
    pushed = _PlanReplay(plan, kick=60, offset=20.0)
    obs, act, gains, info = dagger.late_labels(pushed, [plan], PARAMS, ENV, 150.0, 80)
    assert info["late_labels"] == 20
    assert np.abs(act[0] - (plan.controls[80] + 20.0)).max() > 1.0
    assert np.mean(act[:5] - plan.controls[80:85]) < 0  # against the push, not along it
    assert np.all(np.abs(act) <= 150.0)
    with pytest.raises(ValueError, match="start"):
        dagger.late_labels(pushed, [plan], PARAMS, ENV, 150.0, n)
    with pytest.raises(ValueError, match="late_from"):
        dagger.ImitationConfig(late_from=1.0).validate()
    with pytest.raises(ValueError, match="late_labels"):
        dagger.ImitationConfig(late_labels=-1).validate()


def test_quick_run_with_late_labels_records_the_refitted_model(tmp_path) -> None:
    """``--late-labels``: the run records ``mbcs-late`` beside ``mbcs``, with its labels
    counted, its data grown by them, and the model loadable and acting."""
    from arm_env.train.bc import BCPolicy

    out = tmp_path / "dagger"
    rc = dagger.main(["--quick", "--no-progress", "--methods", "mbcs", "--late-labels", "2",
                      "--late-from", "0.9", "--out", str(out), "--cache",
                      str(tmp_path / "plans")])
    assert rc == 0
    recs = json.loads((out / "reach_point.json").read_text())["records"]
    assert [r["method"] for r in recs] == ["mbcs", "mbcs-late"] * 2
    for base, late in zip(recs[::2], recs[1::2]):
        assert late["expert_labels"] == 2 * 10 - late["late_unlabelled"] > 0
        assert late["transitions"] == base["transitions"] + late["expert_labels"]
    policy = BCPolicy.load(out / "reach_point" / "mbcs-late-4-s0.pt")
    act, state = policy.predict(np.zeros(17, dtype=np.float32))
    assert act.shape == (3,) and np.all(np.isfinite(act)) and state is not None


def test_the_fixed_feature_layer_is_evaluated_once_with_the_same_jacobian() -> None:
    """:func:`dagger.fixed_inputs`: the fit trains the MLP behind the parameter-free feature
    layer on the layer's outputs computed once (in chunks smaller than the data here), and
    the chain rule through the stored feature Jacobian gives the whole network's state
    Jacobian (``torch.func.jacrev`` through the dynamics (2.4) of ``terminal_accel``)."""
    torch = pytest.importorskip("torch")
    rng = np.random.default_rng(5)
    obs = rng.normal(size=(300, 17)) * np.r_[np.ones(6), 5 * np.ones(3), np.ones(8)]
    obs[:, 9] = rng.integers(0, 100, size=300) / 100
    x = np.concatenate((obs, np.eye(3)[rng.integers(0, 3, size=300)]), 1).astype(np.float32)
    act = rng.normal(size=(300, 3)).astype(np.float32)
    cfg = dagger.ImitationConfig(hidden=(16, 16), steps=5, batch_size=32,
                                 features="terminal_accel").validate()
    net = dagger.fit(x, act, cfg, seed=0, bound=1e3, meta={"dt": 1e-2},
                     gains=rng.normal(size=(300, 3, 9))).net
    z = torch.from_numpy(rng.normal(size=(300, 20)).astype(np.float32))
    old_chunk = dagger.FIXED_CHUNK
    dagger.FIXED_CHUNK = 128  # three chunks, the last one short
    try:
        head, inputs, feature_jac = dagger.fixed_inputs(net, z, True, True)
    finally:
        dagger.FIXED_CHUNK = old_chunk
    assert head is net[1] and inputs.shape == (300, 20 + 29)
    assert feature_jac.shape == (300, 29, 9)
    with torch.no_grad():
        np.testing.assert_allclose(head(inputs).numpy(), net(z).numpy(), rtol=1e-6, atol=1e-6)
    direct = torch.func.vmap(torch.func.jacrev(net))(z)[:, :, :9]
    jac = torch.func.vmap(torch.func.jacrev(head))(inputs)
    chained = jac[:, :, :9] + jac[:, :, 20:] @ feature_jac
    np.testing.assert_allclose(chained.detach().numpy(), direct.detach().numpy(),
                               rtol=1e-4, atol=1e-5)
    plain = dagger.fixed_inputs(net, z, False, True)
    assert plain[0] is net and plain[1] is z and plain[2] is None
