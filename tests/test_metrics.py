"""Tests of train/metrics.py: cost ratios, log-space aggregates, stratified bootstrap CIs,
performance profiles and their plot."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from scipy import stats

from arm_env.train import metrics as m


# ---------------------------------------------------------------------- per episode
def test_cost_ratio_known_values() -> None:
    J_star = np.array([3.0, 0.5, 10.0])
    np.testing.assert_allclose(m.cost_ratio(2 * J_star, J_star), [2.0, 2.0, 2.0])
    assert m.cost_ratio(7.0, 7.0) == 1.0
    # Broadcasting: one reference against several runs.
    assert m.cost_ratio(np.ones((4, 3)), J_star).shape == (4, 3)
    # A diverged episode is an infinite ratio, never NaN.
    r = m.cost_ratio([np.inf, 6.0], [2.0, 2.0])
    assert np.isposinf(r[0]) and r[1] == 3.0
    # Below the reference: returned as is, flagged by below_reference.
    J = np.array([5.0 * (1 - 1e-12), 4.0, 5.0])
    np.testing.assert_allclose(m.cost_ratio(J, 5.0), [1 - 1e-12, 0.8, 1.0])
    assert m.below_reference(J, 5.0).tolist() == [False, True, False]


@pytest.mark.parametrize(("J", "J_star", "match"), [
    (np.nan, 1.0, "J contains NaN"),
    ([1.0, -2.0], 1.0, "J must be >= 0"),
    (-np.inf, 1.0, "J must be >= 0"),
    (1.0, 0.0, "J_star must be > 0"),
    (1.0, -3.0, "J_star must be > 0"),
    (1.0, np.inf, "J_star must be finite"),
    (1.0, np.nan, "J_star must be finite"),
    ([], 1.0, "J is empty"),
    ("abc", 1.0, "J must be numeric"),
    ([1.0, 2.0, 3.0], [1.0, 2.0], "do not broadcast"),
])
def test_cost_ratio_rejects_bad_inputs(J, J_star, match) -> None:
    with pytest.raises(ValueError, match=match):
        m.cost_ratio(J, J_star)


def test_normalized_score() -> None:
    J_star, J_zero = np.array([2.0, 10.0]), np.array([102.0, 1010.0])
    np.testing.assert_allclose(m.normalized_score(J_star, J_star, J_zero), [1.0, 1.0])
    np.testing.assert_allclose(m.normalized_score(J_zero, J_star, J_zero), [0.0, 0.0])
    np.testing.assert_allclose(m.normalized_score([52.0, 510.0], J_star, J_zero), [0.5, 0.5])
    # Worse than the zero policy is negative; a diverged episode is -inf, not NaN.
    assert m.normalized_score(202.0, 2.0, 102.0) == pytest.approx(-1.0)
    assert np.isneginf(m.normalized_score(np.inf, 2.0, 102.0))
    with pytest.raises(ValueError, match="J_zero must be > J_star"):
        m.normalized_score(1.0, 5.0, 5.0)
    with pytest.raises(ValueError, match="J_zero must be finite"):
        m.normalized_score(1.0, 5.0, np.inf)


def test_log_ratio_caps_at_documented_ceiling_and_floor() -> None:
    out = m.log_ratio([np.inf, 1e9, 0.0, 100.0])
    np.testing.assert_allclose(out, [6.0, 6.0, -6.0, 2.0])
    assert m.RATIO_CEILING == 1e6 and m.RATIO_FLOOR == 1e-6


# ---------------------------------------------------------------------- point estimates
def test_median_ratio_known_values() -> None:
    # Odd count: the middle ratio.
    assert m.median_ratio([1.0, 1000.0, 10.0]) == pytest.approx(10.0)
    # Even count: geometric mean of the two middle ratios (10 and 100).
    assert m.median_ratio([[1.0, 10.0], [100.0, 1000.0]]) == pytest.approx(10 ** 1.5)
    # Geometric, not arithmetic: one huge ratio does not move it.
    assert m.median_ratio([2.0, 2.0, 1e5]) == pytest.approx(2.0)


def test_iqm_ratio_against_hand_computation() -> None:
    # 8 log-ratios 0..7: drop the 2 lowest and 2 highest, mean of 2, 3, 4, 5 = 3.5.
    ratios = 10.0 ** np.arange(8.0)[::-1]          # order does not matter
    ratios[0] = np.inf                              # 1e7 -> capped at 1e6 (log 6): still dropped
    assert m.iqm_ratio(ratios) == pytest.approx(10 ** 3.5)
    # 10 values: floor(10/4) = 2 dropped at each end, mean of the middle 6.
    logs = np.array([0.1, 0.9, 0.2, 0.3, 0.5, 0.0, 2.0, 0.4, 3.0, 0.6])
    middle = np.sort(logs)[2:8]
    assert m.iqm_ratio(10.0 ** logs) == pytest.approx(10 ** middle.mean())
    # Same as rliable's definition, scipy.stats.trim_mean(x, 0.25), on random data.
    x = np.random.default_rng(3).normal(1.0, 0.7, size=(5, 37))
    assert m.iqm_ratio(10.0 ** x) == pytest.approx(10 ** stats.trim_mean(x, 0.25, axis=None))


def test_success_rate() -> None:
    assert m.success_rate([True, False, False, True]) == 0.5
    assert m.success_rate(np.array([[1, 0, 0], [0, 0, 0]])) == pytest.approx(1 / 6)
    with pytest.raises(ValueError, match="booleans"):
        m.success_rate([0, 2, 1])


# ---------------------------------------------------------------------- aggregate
def _strata(n_tasks: int, per_task: int) -> np.ndarray:
    return np.repeat([f"task{i}" for i in range(n_tasks)], per_task)


def test_aggregate_keys_counts_and_point_estimates() -> None:
    rng = np.random.default_rng(0)
    ratios = 10.0 ** np.abs(rng.normal(0.5, 0.4, size=(3, 12)))
    ratios[1, 4] = np.inf
    ratios[2, 5] = 0.97
    successes = rng.random((3, 12)) < 0.4
    out = m.aggregate(ratios, successes, _strata(3, 4), n_boot=300)
    assert out["median_ratio"] == pytest.approx(m.median_ratio(ratios))
    assert out["iqm_ratio"] == pytest.approx(m.iqm_ratio(ratios))
    assert out["success"] == pytest.approx(successes.mean())
    for key in ("median_ratio", "iqm_ratio", "success"):
        lo, hi = out[f"{key}_ci"]
        assert lo <= out[key] <= hi, key
    assert (out["n_runs"], out["n_episodes"], out["n_strata"], out["n_cells"]) == (3, 12, 3, 36)
    assert (out["n_diverged"], out["n_capped"], out["n_below_reference"]) == (1, 1, 1)
    assert (out["n_boot"], out["confidence"]) == (300, 0.95)
    no_success = m.aggregate(ratios, None, _strata(3, 4), n_boot=50)
    assert no_success["success"] is None and no_success["success_ci"] is None


def test_diverged_episodes_give_finite_aggregates() -> None:
    ratios = np.array([[1.2, 1.5, np.inf, 2.0, np.inf, 1.1, 3.0, np.inf]])
    out = m.aggregate(ratios, ratios < 2.5, n_boot=500)
    values = [out["median_ratio"], out["iqm_ratio"], *out["median_ratio_ci"],
              *out["iqm_ratio_ci"]]
    assert np.isfinite(values).all()
    assert out["n_diverged"] == 3 and out["n_capped"] == 3
    assert out["iqm_ratio_ci"][1] <= m.RATIO_CEILING
    # All diverged: everything sits at the ceiling, still finite.
    dead = m.aggregate(np.full((2, 5), np.inf), np.zeros((2, 5), bool), n_boot=100)
    assert dead["median_ratio"] == pytest.approx(m.RATIO_CEILING)
    assert dead["iqm_ratio_ci"] == pytest.approx((m.RATIO_CEILING, m.RATIO_CEILING))
    assert dead["success"] == 0.0


def test_ci_covers_truth_and_shrinks_with_more_episodes() -> None:
    """Synthetic log10 ratios ~ N(0.8, 0.5), success ~ Bernoulli(0.3): the true geometric
    median and log-IQM are 10**0.8 (a symmetric distribution), the true success rate 0.3."""
    mu, sigma, p = 0.8, 0.5, 0.3
    gen = np.random.default_rng(12)
    covered = {"median_ratio": 0, "iqm_ratio": 0, "success": 0}
    truth = {"median_ratio": 10 ** mu, "iqm_ratio": 10 ** mu, "success": p}
    widths = {40: [], 400: []}
    points = []
    reps = 50
    for i in range(reps):
        for per_task in (10, 100):
            shape = (3, 4 * per_task)
            ratios = 10.0 ** gen.normal(mu, sigma, size=shape)
            succ = gen.random(shape) < p
            out = m.aggregate(ratios, succ, _strata(4, per_task), rng=i, n_boot=400)
            widths[4 * per_task].append(np.log10(out["iqm_ratio_ci"][1] /
                                                 out["iqm_ratio_ci"][0]))
            if per_task == 10:
                points.append(np.log10(out["iqm_ratio"]))
                for key, true in truth.items():
                    lo, hi = out[f"{key}_ci"]
                    covered[key] += lo <= true <= hi
    for key, hits in covered.items():
        assert hits >= 0.84 * reps, (key, hits)     # nominal 95 %; 42 of 50 at least
    # Neither too narrow nor far too wide against the spread of the estimate over data sets
    # (conservative here by design: both runs and episodes are resampled; see
    # stratified_indices).
    assert 0.8 < np.mean(widths[40]) / (2 * 1.96 * np.std(points)) < 2.0
    # Ten times the episodes: about sqrt(10) = 3.2 times narrower.
    assert np.mean(widths[400]) < 0.45 * np.mean(widths[40])


def test_stratified_resampling_keeps_task_shares() -> None:
    """Task A: 35 episodes, optimal and successful; task B: 15 episodes, 1000x and failing.
    Stratified, every replicate holds exactly 35 A and 15 B episodes per run draw, so the
    success rate is 0.7 and the IQM 10**0.3 in each (zero-width CIs); resampling all episodes
    together lets B's share drift and gives wide CIs."""
    strata = np.array(["A"] * 35 + ["B"] * 15)
    ratios = np.where(strata == "A", 1.0, 1000.0)[None, :].repeat(2, axis=0)
    succ = ratios < 2.0
    strat = m.aggregate(ratios, succ, strata, n_boot=1000)
    plain = m.aggregate(ratios, succ, None, n_boot=1000)
    # 100 cells, k = 25 dropped at each end: the middle 50 hold 45 A (log 0) and 5 B (log 3).
    assert strat["iqm_ratio"] == pytest.approx(10 ** 0.3)
    assert strat["success_ci"] == pytest.approx((0.7, 0.7))
    assert strat["iqm_ratio_ci"] == pytest.approx((10 ** 0.3,) * 2)
    assert plain["iqm_ratio"] == strat["iqm_ratio"]          # same data, same point
    lo, hi = plain["success_ci"]
    assert lo < 0.62 and hi > 0.78
    lo, hi = plain["iqm_ratio_ci"]
    assert lo < 10 ** 0.1 and hi > 10 ** 0.5
    # The indices themselves: each stratum only ever draws its own episodes, as many as it has.
    idx = m.stratified_indices((2, 50), strata, n_boot=200, rng=1)
    assert idx.shape == (200, 100)
    episode = idx % 50
    is_b = strata[episode] == "B"
    assert (is_b.sum(axis=1) == 30).all()
    plain_b = (m.stratified_indices((2, 50), None, n_boot=200, rng=1) % 50 >= 35).sum(axis=1)
    assert plain_b.min() < 24 and plain_b.max() > 36


def test_runs_are_resampled() -> None:
    """Run 0 is optimal everywhere, run 1 is 100x everywhere: resampling the runs must let a
    replicate hold run 0 twice (ratio 1) or run 1 twice (100); the point estimate is 10."""
    ratios = np.array([[1.0] * 8, [100.0] * 8])
    strata = _strata(2, 4)
    out = m.aggregate(ratios, None, strata, n_boot=2000, shared_runs=True)
    assert out["median_ratio"] == pytest.approx(10.0)
    assert out["median_ratio_ci"] == pytest.approx((1.0, 100.0))
    idx = m.stratified_indices((2, 8), strata, n_boot=100, rng=0, shared_runs=True)
    runs = idx // 8
    # Shared runs: the first run draw of stratum 0 is that of stratum 1.
    np.testing.assert_array_equal(runs[:, 0], runs[:, 8])
    indep = m.stratified_indices((2, 8), strata, n_boot=100, rng=0) // 8
    assert (indep[:, 0] != indep[:, 8]).any()


def test_determinism_with_a_seed() -> None:
    rng = np.random.default_rng(5)
    ratios = 10.0 ** rng.normal(1.0, 1.0, size=(4, 20))
    succ = rng.random((4, 20)) < 0.5
    strata = _strata(5, 4)
    a = m.aggregate(ratios, succ, strata, rng=7, n_boot=300)
    b = m.aggregate(ratios, succ, strata, rng=7, n_boot=300)
    c = m.aggregate(ratios, succ, strata, rng=8, n_boot=300)
    d = m.aggregate(ratios, succ, strata, rng=np.random.default_rng(7), n_boot=300)
    assert a == b == d
    assert a["iqm_ratio_ci"] != c["iqm_ratio_ci"]
    p1 = m.performance_profile(ratios, strata=strata, rng=3, n_boot=200)
    p2 = m.performance_profile(ratios, strata=strata, rng=3, n_boot=200)
    for x, y in zip(p1, p2):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"ratios": [[1.0, np.nan]]}, "ratios contains NaN"),
    ({"ratios": [[1.0, -1.0]]}, "ratios must be >= 0"),
    ({"ratios": np.ones((2, 2, 2))}, "shape \\(runs, episodes\\)"),
    ({"successes": np.ones((3, 2), bool)}, "successes must have the shape"),
    ({"successes": [[1, 2]]}, "booleans"),
    ({"strata": ["a", "b", "c"]}, "one label per episode"),
    ({"n_boot": 0}, "n_boot must be a positive integer"),
    ({"confidence": 1.5}, "confidence must lie strictly between 0 and 1"),
    ({"rng": "seed"}, "rng must be"),
])
def test_aggregate_rejects_bad_inputs(kwargs, match) -> None:
    args = {"ratios": [[1.0, 2.0]], "successes": [[True, False]], "strata": ["a", "b"],
            **kwargs}
    with pytest.raises(ValueError, match=match):
        m.aggregate(args.pop("ratios"), args.pop("successes"), args.pop("strata"), **args)


def test_aggregate_and_profile_are_fast() -> None:
    rng = np.random.default_rng(0)
    ratios = 10.0 ** rng.normal(1.0, 1.0, size=(5, 100))
    succ = rng.random((5, 100)) < 0.3
    strata = _strata(5, 20)
    m.aggregate(ratios, succ, strata, n_boot=10)            # warm-up
    t0 = time.perf_counter()
    m.aggregate(ratios, succ, strata, n_boot=2000)
    t1 = time.perf_counter()
    m.performance_profile(ratios, strata=strata, n_boot=2000)
    t2 = time.perf_counter()
    assert t1 - t0 < 1.0 and t2 - t1 < 1.0, (t1 - t0, t2 - t1)


# ---------------------------------------------------------------------- profile
def test_performance_profile_known_values() -> None:
    prof, lo, hi = m.performance_profile([1.0, 2.0, 4.0, 8.0], [0.5, 1.0, 2.0, 3.0, 8.0, 1e9],
                                         n_boot=200)
    np.testing.assert_allclose(prof, [0.0, 0.25, 0.5, 0.5, 1.0, 1.0])
    assert lo[-1] == hi[-1] == 1.0 and lo[0] == hi[0] == 0.0
    # J* reproduced up to rounding counts at tau = 1; a real 1e-6 excess does not.
    prof, _, _ = m.performance_profile([1 + 4e-15, 1.0, 1 + 1e-6, 2.0], [1.0], n_boot=10)
    assert prof[0] == 0.5


def test_performance_profile_monotone_and_reaches_one() -> None:
    rng = np.random.default_rng(9)
    ratios = 10.0 ** rng.exponential(0.8, size=(3, 30))
    taus = np.logspace(0, 4, 120)
    prof, lo, hi = m.performance_profile(ratios, taus, _strata(3, 10), n_boot=500)
    for curve in (prof, lo, hi):
        assert (np.diff(curve) >= 0).all()
    assert (lo <= hi).all() and (lo <= prof + 1e-12).all() and (prof <= hi + 1e-12).all()
    assert (prof[taus >= ratios.max()] == 1.0).all()
    assert (prof[taus < ratios.max()] < 1.0).all()
    # A diverged episode is below every finite threshold's reach.
    ratios[0, 0] = np.inf
    prof_inf, _, _ = m.performance_profile(ratios, [1e300], n_boot=50)
    assert prof_inf[0] == pytest.approx(1 - 1 / ratios.size)


def test_plot_is_a_valid_png(tmp_path) -> None:
    PIL = pytest.importorskip("PIL.Image")
    rng = np.random.default_rng(4)
    profiles = {
        "near-optimal": 10.0 ** rng.exponential(0.02, size=(3, 20)),
        "learned": 10.0 ** rng.normal(1.5, 0.8, size=(3, 20)),
    }
    path = tmp_path / "sub" / "profile.png"
    out = m.plot_performance_profiles(profiles, path, strata=_strata(5, 4), n_boot=200)
    assert out == path and path.is_file()
    with PIL.open(path) as img:
        img.verify()
    with PIL.open(path) as img:
        assert img.format == "PNG" and img.size[0] >= 600 and img.size[1] >= 400
    assert sorted(p.name for p in path.parent.iterdir()) == ["profile.png"]  # no temp left
    with pytest.raises(ValueError, match="nothing to plot"):
        m.plot_performance_profiles({}, tmp_path / "empty.png")


def test_format_interval() -> None:
    assert m.format_interval(1.03, 1.01, 1.06) == "1.03 [1.01, 1.06]"
    assert m.format_interval(3.6, 2.64, 3.6) == "3.60 [2.64, 3.60]"
    assert m.format_interval(248.2, 120.0, 530.4) == "248 [120, 530]"
    assert m.format_interval(0.05, 0.0, 0.15, scale=100) == "5.00 [0.00, 15.0]"
    assert m.format_interval(12345.0, 1000.0, np.inf) == "1.23e+04 [1.00e+03, inf]"
    assert m.format_interval(2.0) == "2.00"
    assert m.format_interval(None) == "n/a"


def test_import_does_not_load_matplotlib() -> None:
    code = ("import sys, arm_env.train.metrics; "
            "sys.exit(int('matplotlib' in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0
