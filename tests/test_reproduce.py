"""The thesis reproduction (``arm-rod reproduce``): files, rows, numbers vs a direct solve."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from arm_env import ArmParams, make_task
from arm_env.baselines import reproduce as rp
from arm_env.baselines.ilqr import ILQRConfig, solve
from arm_env.baselines.reproduction_markdown import render_markdown
from arm_env.baselines.reproduction_notes import format_cm, format_cost
from arm_env.baselines.reproduction_problems import POINT_FIGURES, QUICK_DT
from arm_env.baselines.warm_start import warm_starts

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FIGURES = ("2", "3", "4", "5", "6", "7", "8", "9")


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> rp.Reproduction:
    return rp.reproduce(tmp_path_factory.mktemp("repro"), quick=True)


def _summary_rows(md: str) -> dict[str, list[str]]:
    """Rows of the summary table by figure number (several rows per figure allowed)."""
    section = md.split("## Summary", 1)[1].split("\n## ", 1)[0]
    rows: dict[str, list[str]] = {}
    for line in section.splitlines():
        m = re.match(r"\| (\d) \|", line)
        if m:
            rows.setdefault(m.group(1), []).append(line)
    return rows


def test_writes_report_and_valid_pngs(quick: rp.Reproduction) -> None:
    out = quick.out_dir
    md = (out / "reproduction.md").read_text(encoding="utf-8")
    assert md.startswith("# Reproduction")
    assert len(quick.images) >= 8
    for img in quick.images:
        data = img.read_bytes()
        assert len(data) > 1000 and data[:8] == PNG_MAGIC, img
        assert f"]({img.name})" in md, f"{img.name} not embedded in the markdown"
    for ref in re.findall(r"\]\(([^)]+\.png)\)", md):
        assert (out / ref).is_file(), ref
    leftovers = [p.name for p in Path(out).iterdir() if p.name.startswith(".")]
    assert not leftovers, f"temporary files left behind: {leftovers}"


def test_one_row_per_figure(quick: rp.Reproduction) -> None:
    md = quick.report.read_text(encoding="utf-8")
    rows = _summary_rows(md)
    assert set(rows) == set(FIGURES)
    for fig in ("3", "4", "5"):
        assert any("reach_state" in r for r in rows[fig])
    assert "14 from zeros" in rows["3"][0] and "4 from warm start" in rows["4"][0]
    for fig, name in POINT_FIGURES:
        assert name in rows[fig][0]
    assert "## Discrepancies with the thesis" in md


def test_numbers_equal_a_direct_solve(quick: rp.Reproduction) -> None:
    md = quick.report.read_text(encoding="utf-8")
    rows = _summary_rows(md)
    params = ArmParams(inertia="thesis", dt=QUICK_DT)
    task = make_task("reach_state", params, preset="thesis")
    cfg = ILQRConfig(stop="thesis", eps=1e-2, second_order=False)  # the thesis's iLQR
    zero = solve(task, params, None, cfg)
    warm = solve(task, params, warm_starts(task, params, "thesis")["warm"], cfg)
    fig3 = rows["3"][0]
    assert f"**{zero.iterations} it, J={format_cost(zero.cost)}**" in fig3
    assert f"**{warm.iterations} it, J={format_cost(warm.cost)}**" in rows["4"][0]
    # the detail table carries the parts of J
    t = zero.cost_terms
    detail = (f"| zeros | {format_cost(zero.cost_history[0])} | {zero.iterations} | (4.1) | "
              f"{format_cost(zero.cost)} | {format_cost(t['terminal'])} | "
              f"{format_cost(t['running'])} | {format_cost(t['effort'])} | "
              f"{format_cm(zero.final_distance)} |")
    assert detail in md
    # a §6 task in the physical convention with the default preset
    p2 = ArmParams(dt=QUICK_DT)
    t2 = make_task("reach_point", p2)
    s2 = solve(t2, p2, None, cfg)
    assert f"{s2.iterations} it, J={format_cost(s2.cost)}" in rows["6"][0]
    # the stored solutions are those the markdown reports
    stored = quick.problems["reach_state/thesis"].runs["zeros"]
    np.testing.assert_allclose(stored.controls, zero.controls)
    assert stored.iterations == zero.iterations


def test_report_is_a_function_of_the_solutions(quick: rp.Reproduction) -> None:
    """No date and no run time in reproduction.md (a rerun of the same code rewrites the same
    committed file, so ``arm-rod main`` leaves results/ unchanged): the text on disk is what
    the solutions render to, and nothing in it looks like a clock."""
    md = quick.report.read_text(encoding="utf-8")
    ff_image = quick.images[0].name
    conv_image = next(r.image for r in quick.rows if r.figure == "5")
    assert md == render_markdown(quick.rows, quick.problems, quick.free_fall, quick.quick,
                                 ff_image, conv_image)
    assert not re.search(r"run time|wall time|\d{4}-\d{2}-\d{2}|\b\d{1,2}:\d{2}\b|UTC", md,
                         re.IGNORECASE)


def test_expert_is_no_worse_than_any_run(quick: rp.Reproduction) -> None:
    for pr in quick.problems.values():
        best = min(s.cost for s in pr.runs.values())
        assert pr.expert.cost <= best * (1 + 1e-6), pr.setup


def test_main_parses_arguments(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    seen: dict[str, object] = {}

    def fake(out_dir: str, quick: bool = False, verbose: bool = False) -> object:
        seen.update(out_dir=out_dir, quick=quick)
        return type("R", (), {"time_s": 0.0})()

    monkeypatch.setattr(rp, "reproduce", fake)
    assert rp.main(["--out", str(tmp_path), "--quick"]) == 0
    assert seen == {"out_dir": str(tmp_path), "quick": True}
