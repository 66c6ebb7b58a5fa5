"""Metrics that separate good policies from bad ones: cost ratios, success, bootstrap CIs.

The mean normalized score cannot tell a near-optimal policy from a poor one: the zero policy
costs 10^3 to 10^5 times the optimum, so a score of 0.99 can still be a cost 30 times the
optimal one. The yardstick here is the **cost ratio** ``J / J*`` of each episode, ``J*``
being the iLQR expert's cost on that very task instance (1 = optimal).

Per episode: :func:`cost_ratio`, :func:`normalized_score` and success (from the env's
``info["is_success"]``).

Aggregates over a ``(runs, episodes)`` matrix (runs = training seeds, episodes = suite
instances, grouped into task strata), each with a percentile confidence interval from a
stratified bootstrap (:func:`stratified_indices`):

* :func:`median_ratio`: the geometric median, ``10 ** median(log10 J/J*)``;
* :func:`iqm_ratio`: the interquartile mean on ``log10``, back-transformed,
  ``10 ** IQM(log10 J/J*)``;
* :func:`success_rate`: the fraction of successful episodes;
* :func:`aggregate`: all three with their intervals and the counts, in one dict;
* :func:`performance_profile` / :func:`plot_performance_profiles`: the fraction of episodes
  with ``J / J* <= tau`` against ``tau`` (log axis), with a bootstrap band.

**Diverged episodes.** A diverged episode has ``J = +inf`` and ratio ``+inf``. It stays
``+inf`` per episode and in the profile (it is below no threshold), but enters the log-space
aggregates as ``log10(RATIO_CEILING) = 6``: a ratio of a million is as bad as a ratio can
usefully be, and the cap keeps the IQM finite. The median and IQM only feel the cap through
the rank of the diverged episodes, not their (infinite) value; ``n_capped`` in
:func:`aggregate` says how many episodes were capped. Ratios below ``RATIO_FLOOR`` (only
possible when ``J`` is far below ``J*``) are raised to it, symmetrically.

**Ratios below 1.** ``J*`` comes from a local optimizer, so a policy may find a cheaper
trajectory (``J < J*``). Such ratios are returned and aggregated as they are (they are a
finding about the reference, not an input error); :func:`below_reference` flags them and
:func:`aggregate` counts them (``n_below_reference``).

Only numpy and scipy at import time; matplotlib is imported inside the plot function.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from arm_env.atomic import atomic_write

RATIO_CEILING = 1e6
"""Ratios above this (diverged episodes, ``J = inf``, included) enter log-space aggregates
as this value."""
RATIO_FLOOR = 1e-6
"""Ratios below this enter log-space aggregates as this value (``J = 0`` included)."""
BELOW_REFERENCE_RTOL = 1e-9
"""Relative tolerance under which ``J < J*`` counts as "below the reference"."""
DEFAULT_N_BOOT = 2000
DEFAULT_CONFIDENCE = 0.95
DEFAULT_TAUS = np.logspace(0.0, 4.0, 161)
"""Thresholds of the performance profile: 1 to 1e4, 40 per decade."""

RngLike = int | np.random.Generator | None


# ---------------------------------------------------------------------- validation
def _as_float_array(x: ArrayLike, name: str) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be numeric, got {x!r}") from err
    if arr.size == 0:
        raise ValueError(f"{name} is empty")
    return arr


def _check_costs(J: ArrayLike, name: str = "J") -> np.ndarray:
    """Costs: finite or ``+inf`` (diverged), non-negative, never NaN."""
    arr = _as_float_array(J, name)
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN at {np.argwhere(np.isnan(arr))[:5].tolist()} "
                         "(an episode without a cost; a diverged episode has J = +inf)")
    if (arr < 0).any():
        bad = arr[arr < 0].ravel()[:3].tolist()
        raise ValueError(f"{name} must be >= 0 (a sum of non-negative cost terms), got {bad}")
    return arr


def _check_reference(J_star: ArrayLike, name: str = "J_star") -> np.ndarray:
    """Reference costs: finite and strictly positive."""
    arr = _as_float_array(J_star, name)
    if not np.isfinite(arr).all():
        bad = arr[~np.isfinite(arr)].ravel()[:3].tolist()
        raise ValueError(f"{name} must be finite, got {bad}")
    if (arr <= 0).any():
        bad = arr[arr <= 0].ravel()[:3].tolist()
        raise ValueError(f"{name} must be > 0 (the ratio J / J* is undefined), got {bad}")
    return arr


def _check_ratios(ratios: ArrayLike, name: str = "ratios") -> np.ndarray:
    """Cost ratios as a 2-D ``(runs, episodes)`` array; a 1-D array is one run."""
    arr = _check_costs(ratios, name)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (runs, episodes), got shape {arr.shape}")
    return arr


def _check_successes(successes: ArrayLike, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(successes)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.shape != shape:
        raise ValueError(f"successes must have the shape of ratios {shape}, got {arr.shape}")
    if arr.dtype != bool:
        num = _as_float_array(arr, "successes")
        if not np.isin(num, (0.0, 1.0)).all():
            raise ValueError("successes must be booleans (or 0/1), got values "
                             f"{np.unique(num[~np.isin(num, (0.0, 1.0))])[:3].tolist()}")
        arr = num.astype(bool)
    return arr


def _check_strata(strata: ArrayLike | None, n_episodes: int) -> np.ndarray:
    """Integer stratum codes, one per episode (``None``: one stratum)."""
    if strata is None:
        return np.zeros(n_episodes, dtype=np.intp)
    labels = np.asarray(strata)
    if labels.ndim != 1 or labels.shape[0] != n_episodes:
        raise ValueError(f"strata must hold one label per episode ({n_episodes}), "
                         f"got shape {labels.shape}")
    _, codes = np.unique(labels, return_inverse=True)
    return codes.astype(np.intp).ravel()


def _rng(rng: RngLike) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or (isinstance(rng, int | np.integer) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    raise ValueError(f"rng must be an int seed, a numpy Generator or None, got {rng!r}")


def _check_boot(n_boot: int, confidence: float) -> None:
    if not isinstance(n_boot, int | np.integer) or n_boot < 1:
        raise ValueError(f"n_boot must be a positive integer, got {n_boot!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie strictly between 0 and 1, got {confidence!r}")


# ---------------------------------------------------------------------- per episode
def cost_ratio(J: ArrayLike, J_star: ArrayLike) -> np.ndarray:
    """Elementwise cost ratio ``J / J*`` (1 = optimal), broadcasting ``J`` against ``J_star``.

    ``J`` may be ``+inf`` (a diverged episode), which gives a ratio of ``+inf``, never NaN.
    ``J`` below ``J*`` is returned as is: ``J*`` then was not optimal for that instance
    (see :func:`below_reference`). Raises ``ValueError`` for NaN or negative ``J`` and for
    ``J_star`` that is not finite and positive.
    """
    J = _check_costs(J)
    J_star = _check_reference(J_star)
    try:
        return np.asarray(J / J_star, dtype=float)
    except ValueError as err:
        raise ValueError(f"J {J.shape} and J_star {J_star.shape} do not broadcast") from err


def below_reference(J: ArrayLike, J_star: ArrayLike,
                    rtol: float = BELOW_REFERENCE_RTOL) -> np.ndarray:
    """Boolean mask of episodes cheaper than the reference: ``J < J* (1 - rtol)``.

    ``True`` means the iLQR reference ``J*`` was not optimal for that instance (a local
    optimum, or a solver stopped early); the ratio is still reported as is.
    """
    J = _check_costs(J)
    J_star = _check_reference(J_star)
    return np.asarray(J < J_star * (1.0 - rtol))


def normalized_score(J: ArrayLike, J_star: ArrayLike, J_zero: ArrayLike) -> np.ndarray:
    """Normalized score ``(J_zero - J) / (J_zero - J*)``: 1 = optimal, 0 = the zero policy.

    Elementwise with broadcasting. A diverged episode (``J = +inf``) scores ``-inf``.
    Raises ``ValueError`` for invalid costs (see :func:`cost_ratio`), a non-finite
    ``J_zero`` or ``J_zero <= J_star`` (the zero policy no worse than the optimum leaves the
    score undefined).
    """
    J = _check_costs(J)
    J_star = _check_reference(J_star)
    J_zero = _check_reference(J_zero, "J_zero")
    if (J_zero <= J_star).any():
        raise ValueError("J_zero must be > J_star (the zero policy costs more than the "
                         "optimum), otherwise the normalized score is undefined")
    with np.errstate(invalid="ignore"):
        return np.asarray((J_zero - J) / (J_zero - J_star), dtype=float)


def log_ratio(ratios: ArrayLike) -> np.ndarray:
    """``log10`` of cost ratios, clipped to ``[log10 RATIO_FLOOR, log10 RATIO_CEILING]``.

    This is how ratios enter :func:`median_ratio` and :func:`iqm_ratio`: a diverged episode
    (``+inf``) becomes ``6``, a ratio of 0 becomes ``-6``.
    """
    arr = _check_costs(ratios, "ratios")
    return np.log10(np.clip(arr, RATIO_FLOOR, RATIO_CEILING))


# ---------------------------------------------------------------------- statistics
def _iqm_rows(x: np.ndarray) -> np.ndarray:
    """Interquartile mean of each row: drop ``floor(n/4)`` lowest and highest, average."""
    n = x.shape[-1]
    k = n // 4
    s = np.sort(x, axis=-1)
    return s[..., k:n - k].mean(axis=-1)


def median_ratio(ratios: ArrayLike) -> float:
    """Geometric median of cost ratios: ``10 ** median(log_ratio(ratios))`` over all cells.

    With an even count the two middle ratios are averaged in log space (their geometric mean).
    """
    return float(10.0 ** np.median(log_ratio(ratios)))


def iqm_ratio(ratios: ArrayLike) -> float:
    """Interquartile mean of cost ratios on ``log10``, back-transformed: ``10 ** IQM``.

    The IQM drops the ``floor(n/4)`` lowest and the ``floor(n/4)`` highest of the ``n``
    log-ratios and averages the rest (``scipy.stats.trim_mean(x, 0.25)``, as rliable does).
    """
    return float(10.0 ** _iqm_rows(log_ratio(ratios).ravel()[None, :])[0])


def success_rate(successes: ArrayLike) -> float:
    """Fraction of successful episodes (booleans or 0/1)."""
    arr = np.asarray(successes)
    return float(_check_successes(arr, (1, arr.size) if arr.ndim <= 1 else arr.shape).mean())


# ---------------------------------------------------------------------- bootstrap
def stratified_indices(shape: tuple[int, int], strata: ArrayLike | None = None,
                       n_boot: int = DEFAULT_N_BOOT, rng: RngLike = 0,
                       shared_runs: bool = False) -> np.ndarray:
    """Flat cell indices of ``n_boot`` stratified bootstrap resamples of a ``(runs, episodes)``
    matrix of shape ``shape``: an array ``(n_boot, runs * episodes)`` of
    ``run * episodes + episode``.

    The design follows rliable's ``StratifiedBootstrap``, in which every task (stratum)
    resamples its runs on its own, so each resample keeps each task's share of the data. Here
    a task has several episodes (suite instances) per run, so each stratum ``s`` with ``n_s``
    episodes draws, per replicate,

    * ``runs`` run indices with replacement (the training-seed level), and
    * ``n_s`` of its own episodes with replacement (the instance level),

    and contributes the ``runs x n_s`` cells of that outer product. A replicate thus has
    exactly the shape and the per-task counts of the data: a task with many episodes weighs
    in every replicate as much as in the data, never more, and a small task never drops out.
    The runs of different strata are drawn independently, as in rliable (a policy is trained
    per task, so run ``r`` of task A and run ``r`` of task B are separate trainings); with
    ``shared_runs=True`` one run draw serves all strata (one multi-task policy per seed).
    ``strata=None`` is a single stratum: plain resampling of runs and of episodes.

    Calibration (percentile 95 % intervals of the log-IQM, 100 synthetic data sets of
    ``runs x 40`` episodes in 4 tasks, log-ratios normal with standard deviation 0.5): with
    independent per-task run effects (sd 0.3) the intervals covered the truth 92/100 times
    with 3 runs (width 0.98 times the true ``2 x 1.96`` standard errors) and 99/100 with 10
    runs (1.27); with no run effect at all they are conservative (1.56 times, 100/100),
    because resampling both crossed factors counts the episode noise twice; with a seed
    effect shared by all tasks and only 3 runs they undercover (77/100 with
    ``shared_runs=True``, 71/100 without): 3 seeds cannot show the spread of seeds.
    """
    n_runs, n_episodes = (int(v) for v in shape)
    if n_runs < 1 or n_episodes < 1:
        raise ValueError(f"shape must be (runs >= 1, episodes >= 1), got {shape!r}")
    codes = _check_strata(strata, n_episodes)
    _check_boot(n_boot, 0.5)
    gen = _rng(rng)
    shared = gen.integers(0, n_runs, size=(n_boot, n_runs)) if shared_runs else None
    blocks = []
    for s in range(int(codes.max()) + 1):
        cols = np.flatnonzero(codes == s)
        runs = shared if shared is not None else gen.integers(0, n_runs, size=(n_boot, n_runs))
        eps = cols[gen.integers(0, cols.size, size=(n_boot, cols.size))]
        blocks.append((runs[:, :, None] * n_episodes + eps[:, None, :]).reshape(n_boot, -1))
    return np.concatenate(blocks, axis=1)


def _interval(boot: np.ndarray, confidence: float) -> tuple[float, float]:
    alpha = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(boot, [alpha, 100.0 - alpha], axis=0)
    return float(lo), float(hi)


def aggregate(ratios: ArrayLike, successes: ArrayLike | None = None,
              strata: ArrayLike | None = None, *, rng: RngLike = 0,
              n_boot: int = DEFAULT_N_BOOT, confidence: float = DEFAULT_CONFIDENCE,
              shared_runs: bool = False) -> dict[str, Any]:
    """Median and IQM of ``J / J*`` and the success rate, with stratified bootstrap CIs.

    ``ratios`` (and ``successes``) have shape ``(runs, episodes)`` (1-D: one run);
    ``strata`` holds one task label per episode (``None``: one stratum). Point estimates pool
    every cell; the intervals are percentile intervals of the statistic over ``n_boot``
    replicates of :func:`stratified_indices` (seeded by ``rng``: the same seed gives the same
    intervals). Returns a JSON-able dict:

    ``median_ratio``, ``iqm_ratio``, ``success`` (fraction; ``None`` without successes),
    each with ``<name>_ci = (lo, hi)``; and ``n_runs``, ``n_episodes``, ``n_strata``,
    ``n_cells``, ``n_diverged`` (ratio ``inf``), ``n_capped`` (ratio above
    ``RATIO_CEILING``, diverged included), ``n_below_reference`` (ratio below
    ``1 - BELOW_REFERENCE_RTOL``), ``n_boot``, ``confidence``.
    """
    r = _check_ratios(ratios)
    n_runs, n_episodes = r.shape
    succ = None if successes is None else _check_successes(successes, r.shape)
    codes = _check_strata(strata, n_episodes)
    _check_boot(n_boot, confidence)
    idx = stratified_indices(r.shape, codes, n_boot, rng, shared_runs)
    logs = log_ratio(r).ravel()
    boot_logs = logs[idx]

    def back(lo_hi: tuple[float, float]) -> tuple[float, float]:
        return float(10.0 ** lo_hi[0]), float(10.0 ** lo_hi[1])

    out: dict[str, Any] = {
        "median_ratio": median_ratio(r),
        "median_ratio_ci": back(_interval(np.median(boot_logs, axis=1), confidence)),
        "iqm_ratio": iqm_ratio(r),
        "iqm_ratio_ci": back(_interval(_iqm_rows(boot_logs), confidence)),
        "success": None, "success_ci": None,
    }
    if succ is not None:
        out["success"] = float(succ.mean())
        out["success_ci"] = _interval(succ.ravel()[idx].mean(axis=1), confidence)
    out.update(
        n_runs=int(n_runs), n_episodes=int(n_episodes), n_strata=int(codes.max()) + 1,
        n_cells=int(r.size), n_diverged=int(np.isinf(r).sum()),
        n_capped=int((r > RATIO_CEILING).sum()),
        n_below_reference=int((r < 1.0 - BELOW_REFERENCE_RTOL).sum()),
        n_boot=int(n_boot), confidence=float(confidence),
    )
    return out


def performance_profile(ratios: ArrayLike, taus: ArrayLike = DEFAULT_TAUS,
                        strata: ArrayLike | None = None, *, rng: RngLike = 0,
                        n_boot: int = DEFAULT_N_BOOT, confidence: float = DEFAULT_CONFIDENCE,
                        shared_runs: bool = False, rtol: float = BELOW_REFERENCE_RTOL
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fraction of episodes with ``J / J* <= tau`` for each ``tau``, with a bootstrap band.

    Compares the raw ratios (a diverged episode, ``inf``, is below no ``tau``), with a
    relative tolerance: ``ratio <= tau * (1 + rtol)``, so that a policy reproducing ``J*``
    up to rounding (a ratio of ``1 + 4e-15``) counts at ``tau = 1``. Returns
    ``(profile, lo, hi)``, each of the shape of ``taus``; ``lo``/``hi`` are pointwise
    percentile bounds over the stratified bootstrap (:func:`stratified_indices`).
    """
    r = _check_ratios(ratios)
    t = _as_float_array(taus, "taus")
    if t.ndim != 1 or np.isnan(t).any():
        raise ValueError(f"taus must be a 1-D array without NaN, got shape {t.shape}")
    codes = _check_strata(strata, r.shape[1])
    _check_boot(n_boot, confidence)
    idx = stratified_indices(r.shape, codes, n_boot, rng, shared_runs)
    flat = r.ravel()
    below = (flat[:, None] <= t[None, :] * (1.0 + rtol)).astype(float)        # (cells, taus)
    # Each replicate is a multiset of the original cells: count the copies, then one matmul.
    n_cells = flat.size
    counts = np.bincount((idx + n_cells * np.arange(n_boot)[:, None]).ravel(),
                         minlength=n_boot * n_cells).reshape(n_boot, n_cells)
    boot = counts @ below / idx.shape[1]                        # (n_boot, taus)
    alpha = 100.0 * (1.0 - confidence) / 2.0
    lo, hi = np.percentile(boot, [alpha, 100.0 - alpha], axis=0)
    return below.mean(axis=0), lo, hi


# ---------------------------------------------------------------------- output
def format_interval(point: float | None, lo: float | None = None, hi: float | None = None,
                    digits: int = 3, scale: float = 1.0) -> str:
    """``point [lo, hi]`` with ``digits`` significant digits, e.g. ``1.03 [1.01, 1.06]``.

    ``scale`` multiplies all three (``100`` for a success fraction in %). ``None`` gives
    ``"n/a"``; without ``lo``/``hi`` only the point is written.
    """
    def fmt(v: float) -> str:
        v = float(v) * scale
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = f"{v:#.{digits}g}"          # keeps trailing zeros: 3.60, not 3.6
        mantissa, e, exponent = text.partition("e")
        return mantissa.rstrip(".") + e + exponent

    if point is None:
        return "n/a"
    if lo is None or hi is None:
        return fmt(point)
    return f"{fmt(point)} [{fmt(lo)}, {fmt(hi)}]"


def plot_performance_profiles(profiles: Mapping[str, ArrayLike], path: str | os.PathLike[str],
                              *, taus: ArrayLike = DEFAULT_TAUS,
                              strata: ArrayLike | Mapping[str, ArrayLike] | None = None,
                              rng: RngLike = 0, n_boot: int = DEFAULT_N_BOOT,
                              confidence: float = DEFAULT_CONFIDENCE,
                              title: str | None = None,
                              colors: Sequence[str] | None = None) -> Path:
    """Plot the performance profile of each policy to a PNG at ``path`` (atomically).

    ``profiles`` maps a policy name to its cost ratios ``(runs, episodes)``; ``strata`` is
    one label array for all or a mapping name -> labels. One curve per policy, a shaded
    ``confidence`` band, log ``tau`` axis over ``taus`` (default 1 to 1e4), as rliable draws
    performance profiles; the axis starts a little left of ``min(taus)`` so that a jump at
    ``tau = 1`` (a near-optimal policy) is visible off the spine. Returns ``path``.
    """
    if not profiles:
        raise ValueError("profiles is empty: nothing to plot")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = _as_float_array(taus, "taus")
    if (t <= 0).any():
        raise ValueError("taus must be > 0 for a log axis")
    gen = _rng(rng)
    palette = list(colors) if colors is not None else [
        "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000",
        "#F0E442"]
    styles = ("-", "--", "-.", ":")  # shifted after each pass of the palette: no pair repeats
    # One extra threshold a little left of the axis start, so that a jump at the first tau
    # (near-optimal policies jump at tau = 1) is drawn off the axis spine.
    left = float(t.min()) / 10 ** 0.06
    t_plot = np.concatenate([[left], t])
    fig, ax = plt.subplots(figsize=(9.0, 4.8), dpi=130)
    try:
        for i, (name, ratios) in enumerate(profiles.items()):
            s = strata.get(name) if isinstance(strata, Mapping) else strata
            r = _check_ratios(ratios, f"ratios of {name!r}")
            prof, lo, hi = performance_profile(r, t_plot, s, rng=gen, n_boot=n_boot,
                                               confidence=confidence)
            color = palette[i % len(palette)]
            label = f"{name} ({r.shape[0]}\u00d7{r.shape[1]})"
            ax.step(t_plot, prof, where="post", color=color, linewidth=2.0,
                    linestyle=styles[(i + i // len(palette)) % len(styles)], label=label)
            ax.fill_between(t_plot, lo, hi, step="post", color=color, alpha=0.15, linewidth=0)
        ax.set_xscale("log")
        ax.set_xlim(left, float(t.max()))
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel(r"$J\,/\,J^*$ (threshold $\tau$)", fontsize=12)
        ax.set_ylabel(r"fraction of episodes with $J/J^* \leq \tau$", fontsize=12)
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", axis="x", alpha=0.12)
        for side in ("top", "right"):
            ax.spines[side].set_visible(False)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=10, frameon=False,
                  title=f"policy (runs\u00d7episodes)\nshaded: {100 * confidence:.0f}% CI",
                  alignment="left")
        ax.set_title(title or "Performance profiles", fontsize=12)
        fig.tight_layout()
        return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png"))
    finally:
        plt.close(fig)
