"""The layers import downwards only: the environment (``arm_env/``) imports neither the expert
(``baselines/``, package ``arm_env.baselines``) nor the learners (``train/``,
``arm_env.train``); the expert does not import the learners; nothing imports ``benchmarks/``.
The environment also imports no plotting, rendering or learning package when it is imported
(matplotlib, pygame, torch, ... only inside the functions that need them).

Every ``import`` statement counts, also one inside a function: a lazy import of a higher layer
is still a dependency on it.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"arm_env": "arm_env", "baselines": "arm_env.baselines", "train": "arm_env.train"}
"""Source folder -> the package it is installed as (pyproject.toml's package-dir)."""
FORBIDDEN = {
    "arm_env": ("arm_env.baselines", "arm_env.train", "benchmarks"),
    "baselines": ("arm_env.train", "benchmarks"),
    "train": ("benchmarks",),
    "tests": ("benchmarks",),
    "scripts": ("benchmarks",),
}
HEAVY = ("matplotlib", "pygame", "PIL", "torch", "stable_baselines3", "sb3_contrib", "minari",
         "h5py", "ray", "scipy", "tqdm", "yaml")
"""Packages the environment must not import at module level."""
NOT_LOADED = ("matplotlib", "pygame", "PIL", "torch", "stable_baselines3", "minari", "h5py",
              "ray")
"""Packages a plain ``import arm_env`` and an episode must not load, directly or through a
dependency (numba loads scipy and yaml itself, so they are not listed)."""


def _package(path: Path) -> str:
    """The dotted package of a source file (for relative imports)."""
    folder = path.relative_to(ROOT).parts[0]
    base = LAYERS.get(folder, folder)
    sub = path.relative_to(ROOT / folder).parent.parts
    return ".".join((base, *sub))


def imported_modules(source: str, package: str) -> list[tuple[int, str, bool]]:
    """``(line, module, at_module_level)`` for every import in ``source``; ``from a import b``
    yields ``a`` and ``a.b`` (``b`` may be a module), relative imports resolved in
    ``package``."""
    tree = ast.parse(source)
    top = {id(node) for node in tree.body}
    for node in tree.body:  # module-level try/if blocks run at import time too
        if isinstance(node, (ast.Try, ast.If)):
            top |= {id(n) for n in ast.walk(node) if isinstance(n, (ast.Import, ast.ImportFrom))}
    out = []
    for node in ast.walk(tree):
        level = id(node) in top
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name, level) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1])
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            out.append((node.lineno, module, level))
            out += [(node.lineno, f"{module}.{alias.name}", level) for alias in node.names]
    return out


def _within(module: str, prefixes: tuple[str, ...]) -> str | None:
    return next((p for p in prefixes if module == p or module.startswith(p + ".")), None)


def violations(folder: str) -> list[str]:
    """Every import under ``ROOT / folder`` that breaks the layering rules."""
    bad = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        if ".venv" in path.parts:
            continue
        source = path.read_text(encoding="utf-8")
        for line, module, at_top in imported_modules(source, _package(path)):
            where = f"{path.relative_to(ROOT)}:{line}"
            hit = _within(module, FORBIDDEN[folder])
            if hit:
                bad.append(f"{where} imports {module} ({folder}/ must not import {hit})")
            if folder == "arm_env" and at_top and _within(module, HEAVY):
                bad.append(f"{where} imports {module} at module level (the environment "
                           f"imports it only where it is needed)")
    return bad


@pytest.mark.parametrize("folder", sorted(FORBIDDEN))
def test_layers_import_downwards_only(folder: str) -> None:
    if not (ROOT / folder).is_dir():
        pytest.skip(f"no {folder}/")
    assert violations(folder) == []


def test_the_import_parser_sees_every_kind_of_import() -> None:
    """The checker itself: lazy, relative, ``from`` and module-level-guarded imports."""
    source = ("import numpy as np\n"
              "try:\n    import matplotlib.pyplot as plt\nexcept ImportError:\n    pass\n"
              "from . import plots\n"
              "from ..train import leaderboard\n"
              "def f():\n    from arm_env.train.bc import BCPolicy\n")
    found = imported_modules(source, "arm_env.baselines")
    assert (1, "numpy", True) in found
    assert (3, "matplotlib.pyplot", True) in found
    assert (6, "arm_env.baselines.plots", True) in found
    assert (7, "arm_env.train.leaderboard", True) in found
    assert (9, "arm_env.train.bc", False) in found
    assert _within("arm_env.train.bc", FORBIDDEN["baselines"]) == "arm_env.train"
    assert _within("arm_env.training", ("arm_env.train",)) is None
    env = imported_modules((ROOT / "arm_env" / "env.py").read_text(), "arm_env")
    assert any(m.startswith("arm_env.") for _, m, _ in env)  # the scan is not vacuous


def test_importing_the_environment_loads_no_higher_layer() -> None:
    """What ``import arm_env`` and ``gym.make`` load, in a fresh interpreter."""
    code = ("import sys, gymnasium as gym, arm_env\n"
            "env = gym.make('ArmHoldingRod-v0'); env.reset(seed=0)\n"
            "env.step(env.action_space.sample())\n"
            f"heavy = {NOT_LOADED!r}\n"
            "bad = sorted(m for m in sys.modules if m.startswith(('arm_env.baselines', "
            "'arm_env.train', 'benchmarks')) or m.split('.')[0] in heavy)\n"
            "print(bad)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
