"""Do random obstacles change the optimum? The check of :mod:`arm_env.placement`.

For each of ``--n`` random instances (start and target drawn as
:func:`arm_env.tasks.sample_task` draws them, the obstacle by
:func:`arm_env.placement.place_obstacle` with ``--placement``; instance ``i`` uses
``numpy.random.default_rng([seed, i])``) the expert
(:func:`arm_env.baselines.expert.solve_expert`) solves

* the barrier-free problem: ``reach_point`` with the same start and target, which is exactly the
  obstacle task with ``w1 = 0`` (same terminal, twist and effort terms; checked on every
  instance);
* ``obstacle`` (``w1 = 1e-2``) and ``obstacle_less`` (``w1 = 1e-4``) with the placed obstacle;

then each problem again from the other two problems' optimal controls (cross-starts, repeated
with each improved solution; the lowest ``J`` is kept: the expert's own starts can miss a basin
that another problem's optimum lies in, and without this ``J*`` with a barrier could come out
below ``J*`` without it). It records whether the barrier-free optimal gripper path enters the
obstacle (its least clearance ``|e^3 - c| - r`` is negative), the relative increase of ``J*``
that each barrier causes, and the least clearance of each optimum. It also measures how far the
point halfway along each cheap approximation of the barrier-free path (first crossing of the
perpendicular at the segment's midpoint) lies from the true optimal path: the straight segment,
the fitted bulge of :mod:`arm_env.placement`, the minimum-jerk joint interpolation to each IK
branch, and the LQ warm start's path (``"tuned"``, each IK branch).

Writes ``--out`` (markdown, atomically) and a figure next to it (``.png``); ``--save`` also
the instances and optimal paths (``.npz``). ``--fit NPZ ...`` instead prints the least-squares
bulge coefficients (:data:`arm_env.placement.BULGE_COEF`) fitted to the barrier-free optima of
saved runs.

Usage: ``NUMBA_NUM_THREADS=1 python scripts/obstacle_relevance.py [--n 100] [--seed 0]
[--out results/obstacle_relevance.md] [--placement close|approach|path] [--quick]
[--no-cross-starts]
[--no-figure] [--save run.npz]``; ``python scripts/obstacle_relevance.py --fit run.npz [...]``.
"""

from __future__ import annotations

import argparse
import datetime
import math
import platform
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from arm_env import placement
from arm_env.atomic import write_text
from arm_env.baselines.expert import solve_expert
from arm_env.baselines.ilqr import ILQRSolution, open_loop_rollout, solve
from arm_env.baselines.kinematics import ELBOWS, ik_targets
from arm_env.baselines.warm_start import warm_start
from arm_env.dynamics import gripper_position
from arm_env.params import ArmParams
from arm_env.tasks import THETA_START, Task, make_task, sample_task, workspace_radii

ROOT = Path(__file__).resolve().parent.parent
FIT_U = np.linspace(0.3, 0.7, 9)  # fractions at which the bulge is fitted
TARGET_ENTER = 0.9
TARGET_INCREASE = 0.05
DEFAULT_PLACEMENT = "close"
ANGLE_BINS = ((-60, 0), (0, 30), (30, 55), (55, 70), (70, 91))  # [deg], for the report
QUICK_EXPERT = {"starts": ("tuned",), "methods": ("ddp",)}  # --quick: one start, one method


# ------------------------------------------------------------------ instances
def draw_instance(params: ArmParams, rng: np.random.Generator) -> tuple[np.ndarray, tuple]:
    """Start state and target, drawn in :func:`arm_env.tasks.sample_task`'s order."""
    theta0 = np.asarray(THETA_START) + rng.uniform(-0.2, 0.2, 3)
    xs = np.concatenate([theta0, np.zeros(6)])
    inner, outer = (round(r, 12) for r in workspace_radii(params))
    radius = rng.uniform(max(outer * 4 / 10, inner + outer / 20), outer * 9 / 10)
    angle = rng.uniform(-np.pi / 3, np.pi / 2)
    return xs, (float(radius * np.cos(angle)), float(radius * np.sin(angle)))


def instance(params: ArmParams, seed: int, i: int, where: str = DEFAULT_PLACEMENT):
    """``(x_start, target, obstacle, same_as_sample_task)`` of instance ``i`` with the
    placement ``where``; the last is ``None`` where ``sample_task`` does not offer it."""
    rng = np.random.default_rng([seed, i])
    xs, target = draw_instance(params, rng)
    obstacle = placement.place_obstacle(params, xs, target, rng, placement=where)
    try:
        sampled = sample_task("obstacle", np.random.default_rng([seed, i]), params,
                              obstacle_placement=where)
    except (TypeError, ValueError):
        return xs, target, obstacle, None
    same = (np.array_equal(sampled.x_start, xs) and np.array_equal(sampled.target_point, target)
            and np.array_equal(sampled.obstacle, obstacle))
    return xs, target, obstacle, same


# ------------------------------------------------------------------ paths
def segment_frame(start: np.ndarray, target) -> tuple[np.ndarray, np.ndarray, float]:
    """Unit direction ``e``, left normal ``n`` and length ``L`` of the start-target segment."""
    d = np.asarray(target, dtype=np.float64) - start
    length = float(np.hypot(*d))
    e = d / length
    return e, np.array([-e[1], e[0]]), length


def crossing(path: np.ndarray, start: np.ndarray, target, u: float) -> np.ndarray | None:
    """First point of ``path`` (K, 2) whose projection on the segment reaches fraction ``u``
    (linearly interpolated), or ``None`` if it never does."""
    e, _, length = segment_frame(start, target)
    proj = (path - start) @ e / length
    hit = np.flatnonzero(proj >= u)
    if hit.size == 0:
        return None
    k = int(hit[0])
    if k == 0:
        return path[0]
    w = (u - proj[k - 1]) / (proj[k] - proj[k - 1])
    return path[k - 1] + w * (path[k] - path[k - 1])


def distance_to_path(point: np.ndarray | None, path: np.ndarray) -> float:
    """Least distance of ``point`` from the polyline's vertices (``inf`` for ``None``)."""
    if point is None:
        return math.inf
    return float(np.min(np.hypot(*(path - point).T)))


def clearance(path: np.ndarray, obstacle) -> float:
    """Least ``|e^3 - c| - r`` along a gripper path [m] (negative: it enters)."""
    cx, cy, r = obstacle
    return float(np.min(np.hypot(path[:, 0] - cx, path[:, 1] - cy)) - r)


def joint_paths(params: ArmParams, task: Task) -> dict[str, np.ndarray]:
    """Gripper paths of the joint-space approximations, per IK branch."""
    x0 = np.asarray(task.x_start)
    s = np.linspace(0.0, 1.0, params.n_steps + 1)[:, None]
    blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5  # minimum jerk, rest to rest
    out = {}
    for elbow, xf in ik_targets(params, task.target_point, reference=x0[:3]).items():
        th = x0[:3] + blend * (xf[:3] - x0[:3])
        out[f"minjerk_{elbow}"] = gripper_position(params, np.pad(th, ((0, 0), (0, 6))))
        u = warm_start(params, x0, xf, "tuned", task)
        states = open_loop_rollout(params, x0[None], u[None])[0]
        out[f"lq_{elbow}"] = gripper_position(params, states)
    return out


# ------------------------------------------------------------------ fit of the bulge
def bulge_samples(start: np.ndarray, target, path: np.ndarray) -> np.ndarray:
    """Offsets of ``path`` across the segment at :data:`FIT_U`, in units of its length, divided
    by ``4 u (1 - u)`` (so that the parabola of :mod:`arm_env.placement` gives the bulge)."""
    e, n, length = segment_frame(start, target)
    out = np.full(len(FIT_U), np.nan)
    for j, u in enumerate(FIT_U):
        p = crossing(path, start, target, u)
        if p is not None:
            out[j] = (p - start) @ n / length / (4 * u * (1 - u))
    return out


def fit_bulge(params: ArmParams, x_starts: Sequence, targets: Sequence,
              paths: Sequence[np.ndarray], trim: float = 3.0, rounds: int = 5) -> np.ndarray:
    """Least-squares coefficients of :func:`arm_env.placement.bulge_features` for the bulge of
    the given barrier-free optimal gripper paths, weighted by the segment length (errors in
    metres), dropping residuals beyond ``trim`` robust standard deviations (1.4826 MAD)."""
    rows, ys, ws = [], [], []
    for xs, t, path in zip(x_starts, targets, paths):
        start = placement.start_gripper(params, xs)
        y = bulge_samples(start, t, path)
        f = placement.bulge_features(params, xs, t)
        length = segment_frame(start, t)[2]
        for v in y[np.isfinite(y)]:
            rows.append(f)
            ys.append(v)
            ws.append(length)
    X, y, w = np.array(rows), np.array(ys), np.array(ws)
    keep = np.ones(len(y), dtype=bool)
    for _ in range(rounds + 1):
        coef = np.linalg.lstsq(X[keep] * w[keep, None], y[keep] * w[keep], rcond=None)[0]
        res = np.abs(X @ coef - y) * w
        keep = res <= trim * 1.4826 * np.median(res[keep])
    return coef


# ------------------------------------------------------------------ one instance
@dataclass
class Row:
    """Results of one instance."""

    index: int
    x_start: np.ndarray
    target: tuple
    obstacle: tuple
    same_as_sample_task: bool | None
    J_free: float
    J_obs: float
    J_less: float
    clear_free: float
    clear_obs: float
    clear_less: float
    approx_err: dict
    paths: dict
    cross_improved: tuple
    seconds: float

    @property
    def enters(self) -> bool:
        return self.clear_free < 0

    @property
    def inc_obs(self) -> float:
        return self.J_obs / self.J_free - 1

    @property
    def inc_less(self) -> float:
        return self.J_less / self.J_free - 1


def _cross_start(task: Task, params: ArmParams, best: ILQRSolution,
                 others: Sequence[ILQRSolution]) -> tuple[ILQRSolution, bool]:
    """``best``, or the solution of ``task`` from another problem's optimal controls where that
    ends lower; and whether it did."""
    improved = False
    for other in others:
        sol = solve(task, params, initial_controls=other.controls)
        if np.isfinite(sol.cost) and sol.cost < best.cost * (1 - 1e-9):
            best, improved = sol, True
    return best, improved


def _cross_starts(tasks: Sequence[Task], params: ArmParams, sols: list[ILQRSolution],
                  max_rounds: int = 4) -> tuple[list[ILQRSolution], list[bool]]:
    """Solve each problem from the others' optimal controls until no solution improves (each
    new solution is tried once as a start for the others); which problems improved."""
    sols = list(sols)
    improved = [False] * len(sols)
    fresh = set(range(len(sols)))  # solutions not yet tried as starts
    for _ in range(max_rounds):
        if not fresh:
            break
        changed = set()
        for k, task in enumerate(tasks):
            sols[k], imp = _cross_start(task, params, sols[k],
                                        [sols[j] for j in sorted(fresh) if j != k])
            if imp:
                improved[k] = True
                changed.add(k)
        fresh = changed
    return sols, improved


def solve_instance(params: ArmParams, seed: int, i: int, cross_starts: bool = True,
                   quick: bool = False, where: str = DEFAULT_PLACEMENT) -> Row:
    """Solve the three problems of instance ``i`` (module docstring) with the obstacle placed
    by ``where``; with ``cross_starts`` each also from the other two problems' optima;
    ``quick``: the expert with one start and method only (:data:`QUICK_EXPERT`, a smoke
    test)."""
    expert = QUICK_EXPERT if quick else {}
    t0 = time.perf_counter()
    xs, target, obstacle, same = instance(params, seed, i, where)
    free = make_task("reach_point", params, x_start=xs, target=target)
    obs = make_task("obstacle", params, x_start=xs, target=target, obstacle=obstacle)
    less = make_task("obstacle_less", params, x_start=xs, target=target, obstacle=obstacle)
    sol_free = solve_expert(free, params, cache=False, **expert)
    # reach_point is the obstacle task without its barrier: the same J on the same trajectory
    zero_w1 = obs.replace(w1=0.0)
    J_check = float(zero_w1.total_cost(params, sol_free.states, sol_free.controls))
    if not math.isclose(J_check, sol_free.cost, rel_tol=1e-9):
        raise AssertionError(f"instance {i}: reach_point J {sol_free.cost} != obstacle task with "
                             f"w1 = 0 {J_check}")
    sol_obs = solve_expert(obs, params, cache=False, **expert)
    sol_less = solve_expert(less, params, cache=False, **expert)
    # each problem also from the other two optima: the expert's starts can miss a basin that
    # another problem's optimum lies in (then J* obstacle < J* free would be possible)
    sols, improved = [sol_free, sol_obs, sol_less], [False, False, False]
    if cross_starts:
        sols, improved = _cross_starts((free, obs, less), params, sols)
    sol_free, sol_obs, sol_less = sols
    paths = {k: gripper_position(params, s.states)
             for k, s in (("free", sol_free), ("obstacle", sol_obs), ("obstacle_less", sol_less))}
    start = placement.start_gripper(params, xs)
    true = paths["free"]
    approx = {"segment": start + 0.5 * (np.asarray(target) - start),
              "bulge": placement.approximate_path(params, xs, target, 0.5,
                                                  placement.COEFS[where])}
    for name, path in joint_paths(params, free).items():
        approx[name] = crossing(path, start, target, 0.5)
    err = {k: distance_to_path(p, true) for k, p in approx.items()}
    for kind in ("minjerk", "lq"):
        err[f"{kind}_better"] = min(err[f"{kind}_{e}"] for e in ELBOWS)
    return Row(i, xs, target, obstacle, same, float(sol_free.cost), float(sol_obs.cost),
               float(sol_less.cost),
               clearance(true, obstacle), clearance(paths["obstacle"], obstacle),
               clearance(paths["obstacle_less"], obstacle), err, paths,
               tuple(improved), time.perf_counter() - t0)


# ------------------------------------------------------------------ report
def _q(values, digits: int = 1, scale: float = 100.0) -> str:
    v = np.asarray(values, dtype=np.float64) * scale
    q1, med, q3 = np.percentile(v, [25, 50, 75])
    return (f"{med:.{digits}f} ({q1:.{digits}f} - {q3:.{digits}f}), "
            f"range {v.min():.{digits}f} - {v.max():.{digits}f}")


APPROX_LABELS = {
    "segment": "straight segment (midpoint)",
    "bulge": "fitted bulge, `arm_env.placement.approximate_path(u=0.5)`",
    "minjerk_up": "minimum-jerk joint interpolation to IK, elbow up",
    "minjerk_down": "minimum-jerk joint interpolation to IK, elbow down",
    "minjerk_better": "minimum-jerk, the closer of the two branches (oracle)",
    "lq_up": "LQ warm start (`tuned`), elbow up",
    "lq_down": "LQ warm start (`tuned`), elbow down",
    "lq_better": "LQ warm start, the closer of the two branches (oracle)",
}


def _git_state() -> str:
    """``HEAD``, whether the placement and this script differ from it, and how many other files
    of the package do (read when the run starts: the code it imported)."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=ROOT, check=True, capture_output=True,
                              text=True, timeout=10).stdout
    own = ("arm_env/placement.py", "scripts/obstacle_relevance.py")
    try:
        head = git("rev-parse", "--short", "HEAD").strip()
        changed = [line[3:] for line in git("status", "--porcelain", "--untracked-files=all",
                                            "--", "arm_env", "baselines", *own).splitlines()]
    except (OSError, subprocess.SubprocessError):
        return "unknown (not a git checkout)"
    mine = [f for f in changed if f in own]
    others = len(changed) - len(mine)
    return (f"`{head}` (at the start; " + (f"uncommitted changes in {', '.join(mine)}; " if mine
                                           else "placement and script as committed; ")
            + f"{others} other uncommitted file(s) in arm_env/ and baselines/)")


def report(rows: list[Row], args: argparse.Namespace, elapsed: float, figure: Path | None,
           git_state: str) -> str:
    """The markdown of a run."""
    n = len(rows)
    enter = np.array([r.enters for r in rows])
    inc_obs = np.array([r.inc_obs for r in rows])
    inc_less = np.array([r.inc_less for r in rows])
    c_free = np.array([r.clear_free for r in rows])
    c_obs = np.array([r.clear_obs for r in rows])
    c_less = np.array([r.clear_less for r in rows])
    med_obs = float(np.median(inc_obs))
    cross = (" / ".join(str(sum(r.cross_improved[k] for r in rows)) for k in range(3))
             + f" of {n}") if not args.no_cross_starts else "off"
    ok_enter = enter.mean() >= TARGET_ENTER
    ok_inc = med_obs >= TARGET_INCREASE
    reach = sum(ArmParams().lengths)
    radius, approach = placement.ON_APPROACH.get(args.placement, (placement.RADIUS, None))
    r_lo, r_hi = (v * reach for v in radius)
    if approach is None:
        where = "at `u ~ U({}, {})` of the way (`BULGE_COEF`)".format(*placement.FRACTION)
    else:
        where = ("with its edge `delta ~ U({:.3f}, {:.3f})` m beyond the least clearance from "
                 "the target, at least {} of the way (`BULGE_COEF_WIDE`)").format(
                     *(v * reach for v in approach), placement.FRACTION_MIN)
    same = [r.same_as_sample_task for r in rows]
    same_text = (f"{sum(bool(v) for v in same)} of {n}" if None not in same
                 else f"n/a (its `obstacle_placement` has no {args.placement!r})")
    lines = [
        "# Do random obstacles change the optimum?",
        "",
        f"* Command: `{args.command}`",
        f"* Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}; git "
        f"commit {git_state}; Python {platform.python_version()} on {platform.machine()}",
        f"* {n} instances (seed {args.seed}, instance `i` drawn with "
        f"`numpy.random.default_rng([{args.seed}, i])`); run time {elapsed:.0f} s "
        f"({elapsed / max(n, 1):.1f} s per instance: three expert solves)",
        f"* Placement `{args.placement}` (`arm_env.placement.place_obstacle`): centre on the "
        f"fitted bulge path {where}, radius `U({r_lo:.2f}, {r_hi:.2f})` m, start and target "
        f"at least `r + {placement.CLEARANCE * reach:.2f}` m outside",
        f"* `sample_task('obstacle', rng, obstacle_placement={args.placement!r})` draws the "
        f"same instance: {same_text}",
        "* Barrier-free problem: `reach_point` with the same start and target (equal to the "
        "obstacle task with `w1 = 0` on every instance)",
        "* Expert: " + ("ONE start and method (`--quick`, a smoke test, not the optimum)"
                        if args.quick else "`solve_expert` defaults (its search as of the "
                        "commit above)")
        + ("" if args.no_cross_starts else ", then cross-starts"),
        "",
        "## Summary",
        "",
        "| quantity | value | target |",
        "|---|---|---|",
        f"| barrier-free optimum enters the obstacle | {enter.sum()} of {n} "
        f"({100 * enter.mean():.0f} %) | >= 90 % ({'met' if ok_enter else 'NOT met'}) |",
        f"| barrier-free optimum's least clearance [cm], median (quartiles) | "
        f"{_q(c_free)} | < 0 |",
        f"| increase of J* by `obstacle` (w1 = 1e-2) [%], median (quartiles) | {_q(inc_obs)} | "
        f"median >= 5 % ({'met' if ok_inc else 'NOT met'}) |",
        f"| increase of J* by `obstacle_less` (w1 = 1e-4) [%], median (quartiles) | "
        f"{_q(inc_less)} | smaller |",
        f"| `obstacle` optimum's least clearance [cm], median (quartiles) | {_q(c_obs)} | |",
        f"| `obstacle_less` optimum's least clearance [cm], median (quartiles) | {_q(c_less)} | |",
        f"| `obstacle` optimum inside the obstacle | {(c_obs < 0).sum()} of {n} | |",
        f"| `obstacle_less` optimum inside (cuts) / within 5 cm of the edge (skims) | "
        f"{(c_less < 0).sum()} / {(np.abs(c_less) < 0.05).sum()} of {n} | |",
        f"| J* increase where the barrier-free optimum enters / misses [%], median, "
        f"`obstacle` | {_med(inc_obs[enter])} / {_med(inc_obs[~enter])} | |",
        f"| J* increase where the barrier-free optimum enters / misses [%], median, "
        f"`obstacle_less` | {_med(inc_less[enter])} / {_med(inc_less[~enter])} | |",
        f"| `obstacle_less` optimum cuts / skims, where the barrier-free optimum enters | "
        f"{(c_less[enter] < 0).sum()} / {(np.abs(c_less[enter]) < 0.05).sum()} of "
        f"{enter.sum()} | |",
        f"| J* lowered by starting from the other two problems' optima: barrier-free / "
        f"`obstacle` / `obstacle_less` | {cross} | |",
        "",
        "### By the target's polar angle",
        "",
        "Above the shoulder (large angles) the barrier-free optimum has near-equal alternatives "
        "(passing the shoulder on its left, or a straighter path), which no single predicted "
        "path catches.",
        "",
        "| target angle [deg] | instances | barrier-free optimum enters | median J* increase, "
        "`obstacle` [%] | median J* increase, `obstacle_less` [%] |",
        "|---|---|---|---|---|",
    ]
    phi = np.degrees([math.atan2(r.target[1], r.target[0]) for r in rows])
    for lo_a, hi_a in ANGLE_BINS:
        m = (phi >= lo_a) & (phi < hi_a)
        if m.any():
            lines.append(f"| [{lo_a}, {hi_a}) | {m.sum()} | {enter[m].sum()} "
                         f"({100 * enter[m].mean():.0f} %) | {_med(inc_obs[m])} | "
                         f"{_med(inc_less[m])} |")
    lines += [
        "",
        "## How well cheap approximations predict the barrier-free optimal path",
        "",
        "Distance [cm] of the approximation's point halfway along the start-target segment (its "
        "first crossing of the perpendicular at the midpoint) from the true barrier-free optimal "
        "gripper path.",
        "",
        "| approximation | median (quartiles) | 90th percentile | < 20 cm |",
        "|---|---|---|---|",
    ]
    for key, label in APPROX_LABELS.items():
        v = np.array([r.approx_err[key] for r in rows])
        lines.append(f"| {label} | {_q(v)} | {100 * np.percentile(v, 90):.1f} | "
                     f"{100 * np.mean(v < 0.2):.0f} % |")
    lines += ["", "## Instances", ""]
    if figure is not None:
        lines += [f"![paths]({figure.name})", "",
                  f"`{figure.name}`: the first instances, gripper paths of the barrier-free, "
                  "`obstacle` and `obstacle_less` optima, the approximate path (dashed) and "
                  "the obstacle.", ""]
    lines += ["| i | target [m] | obstacle (cx, cy, r) [m] | J* free | J* obstacle (+%) | "
              "J* obstacle_less (+%) | clearance free / obstacle / less [cm] | bulge err [cm] |",
              "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        t, o = r.target, r.obstacle
        lines.append(
            f"| {r.index} | ({t[0]:.2f}, {t[1]:.2f}) | ({o[0]:.2f}, {o[1]:.2f}, {o[2]:.2f}) | "
            f"{r.J_free:.3f} | {r.J_obs:.3f} ({100 * r.inc_obs:+.1f}) | {r.J_less:.3f} "
            f"({100 * r.inc_less:+.1f}) | {100 * r.clear_free:.0f} / {100 * r.clear_obs:.0f} / "
            f"{100 * r.clear_less:.0f} | {100 * r.approx_err['bulge']:.0f} |")
    lines.append("")
    return "\n".join(lines)


def _med(v: np.ndarray) -> str:
    return f"{100 * np.median(v):.1f}" if len(v) else "n/a"


def plot(rows: list[Row], params: ArmParams, path: Path, where: str = DEFAULT_PLACEMENT,
         count: int = 6) -> Path | None:
    """Figure of the first ``count`` instances; ``None`` without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from arm_env.atomic import atomic_path

    rows = rows[:count]
    cols = min(3, len(rows))
    nrows = math.ceil(len(rows) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.6 * cols, 5.4 * nrows), squeeze=False)
    u = np.linspace(0.0, 1.0, 101)
    for ax, r in zip(axes.flat, rows):
        cx, cy, rad = r.obstacle
        ax.add_patch(plt.Circle((cx, cy), rad, color="tab:green", alpha=0.3))
        approx = placement.approximate_path(params, r.x_start, r.target, u,
                                            placement.COEFS[where])
        ax.plot(*approx.T, "k--", lw=1, label="approximation")
        ax.plot(*r.paths["free"].T, color="tab:blue", label=f"barrier-free, J {r.J_free:.2f}")
        ax.plot(*r.paths["obstacle"].T, color="tab:red",
                label=f"obstacle, J {r.J_obs:.2f} ({100 * r.inc_obs:+.0f} %)")
        ax.plot(*r.paths["obstacle_less"].T, color="tab:orange",
                label=f"obstacle_less, J {r.J_less:.2f} ({100 * r.inc_less:+.0f} %)")
        ax.plot(*r.paths["free"][0], "ko", mfc="w")
        ax.plot(*r.target, "x", color="tab:red", ms=9)
        ax.plot(0, 0, "ks")
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_title(f"instance {r.index}: barrier-free clearance {100 * r.clear_free:.0f} cm",
                     fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=2,
                  frameon=False)
    for ax in list(axes.flat)[len(rows):]:
        ax.axis("off")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=80, format="png")
    plt.close(fig)
    return path


# ------------------------------------------------------------------ main
def _progress(iterable, total: int, desc: str):
    try:
        from tqdm import tqdm
    except ImportError:
        return iterable
    return tqdm(iterable, total=total, desc=desc, file=sys.stderr)


def save_rows(rows: list[Row], path: Path) -> Path:
    """The instances and the three optimal gripper paths, as ``.npz`` (for :func:`run_fit`)."""
    from arm_env.atomic import atomic_path

    arrays = {
        "index": np.array([r.index for r in rows]),
        "x_start": np.array([r.x_start for r in rows]),
        "target": np.array([r.target for r in rows]),
        "obstacle": np.array([r.obstacle for r in rows]),
        "J": np.array([(r.J_free, r.J_obs, r.J_less) for r in rows]),
        **{f"path_{k}": np.array([r.paths[k] for r in rows]).astype(np.float32)
           for k in ("free", "obstacle", "obstacle_less")},
    }
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
    return path


def run_fit(params: ArmParams, args: argparse.Namespace) -> int:
    """Print the bulge coefficients fitted to the barrier-free optima saved by ``--save``."""
    x_starts, targets, paths = [], [], []
    for name in args.fit:
        with np.load(name) as data:
            x_starts += list(data["x_start"])
            targets += [tuple(t) for t in data["target"]]
            paths += list(data["path_free"].astype(np.float64))
    coef = fit_bulge(params, x_starts, targets, paths)
    print(f"# fitted by `{args.command}` ({len(paths)} instances)")
    print("BULGE_COEF = np.array([")
    for name, c in zip(placement.FEATURE_NAMES, coef):
        print(f"    {c:+.6e},  # {name}")
    print("])")
    err = [distance_to_path(placement.approximate_path(params, xs, t, 0.5, coef), p)
           for xs, t, p in zip(x_starts, targets, paths)]
    print(f"distance of p(0.5) from the optimal path on these instances [cm]: median "
          f"{100 * np.median(err):.1f}, 90th percentile {100 * np.percentile(err, 90):.1f}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n", type=int, default=100, help="number of instances (default 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the instances (default 0)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "obstacle_relevance.md",
                        help="markdown report; the figure goes next to it as .png")
    parser.add_argument("--quick", action="store_true",
                        help="4 instances, no cross-starts, the expert with one start (a smoke "
                             "test)")
    parser.add_argument("--no-cross-starts", action="store_true",
                        help="solve each problem with the expert only, not also from the other "
                             "two problems' optima")
    parser.add_argument("--placement", choices=placement.PLACEMENTS, default=DEFAULT_PLACEMENT,
                        help=f"obstacle placement (default {DEFAULT_PLACEMENT!r})")
    parser.add_argument("--save", type=Path, default=None,
                        help="also save the instances and optimal paths (.npz, for --fit)")
    parser.add_argument("--fit", type=Path, nargs="+", default=None, metavar="NPZ",
                        help="print the bulge coefficients fitted to the barrier-free optima "
                             "of runs saved with --save (no solving, no report)")
    parser.add_argument("--no-figure", action="store_true", help="skip the figure")
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.command = shlex.join(["python", "scripts/obstacle_relevance.py", *argv])
    if args.quick:
        args.n, args.no_cross_starts = 4, True
    if args.n < 1:
        parser.error("--n must be >= 1")
    params = ArmParams()
    if args.fit:
        return run_fit(params, args)
    git_state = _git_state()
    t0 = time.perf_counter()
    rows = [solve_instance(params, args.seed, i, not args.no_cross_starts, args.quick,
                           args.placement)
            for i in _progress(range(args.n), args.n, "instances")]
    elapsed = time.perf_counter() - t0
    figure = None if args.no_figure else plot(rows, params, args.out.with_suffix(".png"),
                                              args.placement)
    text = report(rows, args, elapsed, figure, git_state)
    write_text(args.out, text)
    if args.save is not None:
        save_rows(rows, args.save)
    print(text.split("## How well")[0])
    print(f"wrote {args.out}" + (f" and {figure}" if figure else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
