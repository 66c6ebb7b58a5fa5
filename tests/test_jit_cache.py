"""numba's cache goes stale when a kernel in another file changes: the marker check clears it."""

from __future__ import annotations

from pathlib import Path

from arm_env._jit import KERNEL_SOURCES, _package_cache_dirs, drop_stale_caches


def _cache(folder: Path) -> list[Path]:
    folder.mkdir()
    files = [folder / "riccati._backward_arm-279.py311.nbi",
             folder / "riccati._backward_arm-279.py311.1.nbc", folder / "keep.pyc"]
    for f in files:
        f.write_bytes(b"x")
    return files


def test_caches_are_dropped_when_a_kernel_source_changes(tmp_path: Path) -> None:
    src = tmp_path / "dynamics.py"
    src.write_text("def kernel(): return 1\n")
    nbi, nbc, pyc = _cache(tmp_path / "__pycache__")
    # first sight (no marker): the cache cannot be trusted
    assert set(drop_stale_caches([nbi.parent], [src])) == {nbi, nbc}
    assert pyc.exists() and not nbi.exists()
    # unchanged sources: new cache files are kept
    nbi.write_bytes(b"y")
    assert drop_stale_caches([nbi.parent], [src]) == [] and nbi.exists()
    # an edited kernel: dropped again
    src.write_text("def kernel(): return 2\n")
    assert drop_stale_caches([nbi.parent], [src]) == [nbi]
    # a fresh checkout: the folder is created with its marker, so that caches written next
    # (by another process, say) are kept
    fresh = tmp_path / "pkg" / "__pycache__"
    fresh.parent.mkdir()
    assert drop_stale_caches([fresh], [src]) == [] and (fresh / "arm_env-kernels.sha1").exists()
    (fresh / "f.nbi").write_bytes(b"z")
    assert drop_stale_caches([fresh], [src]) == []
    # missing packages and sources are no error
    assert drop_stale_caches([tmp_path / "nowhere" / "__pycache__"],
                             [tmp_path / "missing.py"]) == []


def test_the_package_watches_its_kernel_files() -> None:
    here = Path(__file__).resolve().parent.parent / "arm_env"
    assert all((here / name).exists() for name in KERNEL_SOURCES)
    dirs = _package_cache_dirs()
    assert dirs[0] == here / "__pycache__"
    assert any(d.parent.name == "baselines" for d in dirs)
