"""Faults during ``arm-rod demos``: a full disk or file-size limit, a kill during the
``--overwrite`` swap, a killed parent of pool workers. Each ends with a clear one-line error and
rc != 0 (or a recoverable state); no dataset is lost and no process is left behind.

Datasets go to ``tmp_path`` (``MINARI_DATASETS_PATH``); subprocess runs use tiny settings
(0.2 s horizon: 200 steps an episode).
"""

from __future__ import annotations

import errno
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytest.importorskip("minari")

from arm_env import atomic  # noqa: E402
from arm_env.train import demos  # noqa: E402

TINY = ["--horizon", "0.2", "--workers", "1", "--no-progress", "--search", "single"]


@pytest.fixture
def root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A fresh Minari datasets root for this test."""
    path = tmp_path / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(path))
    return path


def _cfg(**kw) -> demos.DemoConfig:
    base = {"task": "reach_point", "episodes": 1, "seed": 3, "horizon": 0.2, "workers": 1,
            "progress": False, "search": "single", "dataset_id": "arm/fault-v0"}
    return demos.DemoConfig(**{**base, **kw})


def _episodes(dataset_id: str) -> int:
    import minari

    return int(minari.load_dataset(dataset_id).total_episodes)


def _leftovers(root: Path) -> list[Path]:
    """Temporary build roots and set-aside old copies under ``root``."""
    return sorted(root.glob(demos.TMP_PREFIX + "*")) + sorted(root.rglob(".*.old-keep"))


def _python(code: str, root: Path, preexec=None, timeout: float = 60
            ) -> subprocess.CompletedProcess:
    env = {**os.environ, "MINARI_DATASETS_PATH": str(root)}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env,
                          capture_output=True, text=True, timeout=timeout,
                          preexec_fn=preexec)


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


# ---------------------------------------------------------------------- atomic.py helpers
def _folder(path: Path, text: str) -> Path:
    path.mkdir(parents=True)
    (path / "f.txt").write_text(text)
    return path


def test_replace_dir_interrupted_between_renames_is_recovered(tmp_path: Path,
                                                              monkeypatch) -> None:
    class Interrupt(BaseException):
        pass

    dest, new = _folder(tmp_path / "ds", "old"), _folder(tmp_path / "new", "new")
    real, calls = os.replace, []

    def replace(src, dst):
        calls.append((Path(src), Path(dst)))
        if len(calls) == 2:  # old moved aside; the new folder not yet in place
            raise Interrupt
        real(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(Interrupt):
        atomic.replace_dir(new, dest)
    monkeypatch.setattr(os, "replace", real)
    # an exception there moves the old folder back at once ...
    assert calls[:2] == [(dest, tmp_path / ".ds.old-keep"), (new, dest)]
    assert (dest / "f.txt").read_text() == "old" and (new / "f.txt").exists()
    # ... and after a kill (no exception handler runs) any later reader or writer does
    os.replace(dest, tmp_path / ".ds.old-keep")
    assert atomic.recover_dirs(tmp_path) == [dest]
    assert (dest / "f.txt").read_text() == "old" and not (tmp_path / ".ds.old-keep").exists()
    # a completed swap whose cleanup was killed: the new folder stays, the old copy goes
    _folder(tmp_path / ".ds.old-keep", "stale")
    assert atomic.recover_dir(dest) is None
    assert (dest / "f.txt").read_text() == "old" and not (tmp_path / ".ds.old-keep").exists()
    assert atomic.replace_dir(new, dest) == dest and (dest / "f.txt").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds"]
    assert atomic.recover_dirs(tmp_path / "missing") == []


# ---------------------------------------------------------------------- --overwrite swap
def test_kill_between_the_swap_renames_loses_no_dataset(root: Path) -> None:
    """A real SIGKILL after the old dataset is moved aside and before the new one is moved
    in: the next run (for any dataset) puts the old one back."""
    demos.generate(_cfg(episodes=1))
    final = root / "arm" / "fault-v0"
    res = _python(f"""
        import os, signal
        from pathlib import Path
        from arm_env.train import demos
        real, final = os.replace, Path({str(final)!r})

        def replace(src, dst):
            if Path(dst) == final and demos.TMP_PREFIX in str(src):
                os.kill(os.getpid(), signal.SIGKILL)
            real(src, dst)

        os.replace = replace
        demos.main({["--episodes", "2", "--seed", "3", "--dataset-id", "arm/fault-v0",
                     "--overwrite"] + TINY!r})
        """, root)
    assert res.returncode == -signal.SIGKILL, res.stderr
    assert not final.exists() and (final.parent / ".fault-v0.old-keep").is_dir()
    assert len(list(root.glob(demos.TMP_PREFIX + "*"))) == 1  # the killed run's build root
    demos.generate(_cfg(dataset_id="arm/other-v0"))  # the next run, another dataset
    assert _episodes("arm/fault-v0") == 1 and _leftovers(root) == []


def test_stale_build_root_with_the_only_copy_is_restored_not_deleted(root: Path) -> None:
    """A build root of the earlier layout held the old dataset (``old``) during a swap:
    removing it as stale would delete the only copy."""
    demos.generate(_cfg(episodes=1))
    final = root / "arm" / "fault-v0"
    tmp = root / f"{demos.TMP_PREFIX}{_dead_pid()}-deadbeef"
    tmp.mkdir()
    os.replace(final, tmp / "old")
    assert demos.clean_stale_tmp(root) == [tmp]
    assert _episodes("arm/fault-v0") == 1 and _leftovers(root) == []
    # destination taken (the swap had completed): the old copy goes with the root
    tmp.mkdir()
    shutil.copytree(final, tmp / "old")
    meta = json.loads((tmp / "old" / "data" / "metadata.json").read_text())
    assert meta["dataset_id"] == "arm/fault-v0"
    assert demos.clean_stale_tmp(root) == [tmp] and _episodes("arm/fault-v0") == 1
    # an unidentifiable dataset in a stale root is kept, with a warning
    tmp.mkdir()
    (tmp / "old").mkdir()
    with pytest.warns(RuntimeWarning, match="could not be identified"):
        assert demos.clean_stale_tmp(root) == []
    assert (tmp / "old").is_dir()


# ---------------------------------------------------------------------- full disk
def test_write_error_ends_with_one_line_and_keeps_the_old_dataset(root: Path, monkeypatch,
                                                                 capsys) -> None:
    """``OSError(ENOSPC)`` injected at the write (it runs in the writer process, which
    inherits the patch)."""
    demos.generate(_cfg(episodes=1))

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "main_data.hdf5")

    monkeypatch.setattr("minari.create_dataset_from_buffers", full)
    # the writer must be forked to see the patch (an earlier test may have loaded Ray, after
    # which the writer is spawned: train/demos.py::_fork_is_safe)
    monkeypatch.setattr(demos, "_fork_is_safe", lambda: True)
    rc = demos.main(["--episodes", "2", "--seed", "3", "--dataset-id", "arm/fault-v0",
                     "--overwrite"] + TINY)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert err[-1].startswith("arm-rod demos: error: cannot write Minari dataset 'arm/fault-v0'")
    assert "No space left on device" in err[-1] and "free" in err[-1]
    assert str(root / "arm" / "fault-v0") in err[-1] and "existing dataset is unchanged" in err[-1]
    assert _episodes("arm/fault-v0") == 1 and _leftovers(root) == []
    # the same in the API: DatasetWriteError, an OSError with the errno
    with pytest.raises(demos.DatasetWriteError, match="No space left") as info:
        demos.generate(_cfg(dataset_id="arm/new-v0"))
    assert info.value.errno == errno.ENOSPC and not (root / "arm" / "new-v0").exists()


def test_no_free_space_is_refused_before_any_episode(root: Path, monkeypatch, capsys) -> None:
    demos.generate(_cfg(episodes=1))
    usage = demos.shutil.disk_usage(root)
    monkeypatch.setattr(demos.shutil, "disk_usage",
                        lambda path: usage._replace(free=100_000))

    def no_episodes(*args, **kwargs):
        raise AssertionError("episodes computed although the dataset cannot be written")

    monkeypatch.setattr(demos, "_run_process", no_episodes)
    rc = demos.main(["--episodes", "20", "--dataset-id", "arm/fault-v0", "--overwrite"] + TINY)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1 and len(err) == 1
    assert err[0].startswith("arm-rod demos: error: no room for Minari dataset 'arm/fault-v0'")
    assert str(root) in err[0] and "0.1 MB free" in err[0]
    assert _episodes("arm/fault-v0") == 1 and _leftovers(root) == []


def _fsize_limit(n_bytes: int):
    def preexec() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, resource.getrlimit(
            resource.RLIMIT_FSIZE)[1]))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # EFBIG instead of death (python's own)

    return preexec


@pytest.mark.parametrize("precheck", [True, False], ids=["precheck", "h5py-write"])
def test_file_size_limit_ends_cleanly(root: Path, precheck: bool) -> None:
    """``ulimit -f 100``: before, h5py crashed (rc 139) closing the file after EFBIG.

    With the pre-check patched out the write itself fails (the writer process reports it and
    leaves before h5py's crash)."""
    demos.generate(_cfg(episodes=1))
    patch = "" if precheck else "demos.check_space = lambda *args: None"
    res = _python(f"""
        from arm_env.train import demos
        {patch}
        raise SystemExit(demos.main({["--episodes", "3", "--dataset-id", "arm/fault-v0",
                                      "--overwrite"] + TINY!r}))
        """, root, preexec=_fsize_limit(100 * 1024))
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("arm-rod demos")]
    assert res.returncode == 1, res.stderr[-3000:]
    assert len(lines) == 1 and "Segmentation" not in res.stderr, res.stderr[-3000:]
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    if precheck:
        assert "exceeds the file-size limit (ulimit -f) of 0.102 MB" in lines[0]
    else:
        assert "[Errno 27] File too large" in lines[0] and "main_data.hdf5" in lines[0]
        assert "existing dataset is unchanged" in lines[0]
    assert _episodes("arm/fault-v0") == 1 and _leftovers(root) == []


def test_writer_process_death_is_reported(root: Path, monkeypatch) -> None:
    """A writer that dies without a word (h5py's segfault, the OOM killer) is an error too."""

    def crash(*args, **kwargs):
        import faulthandler

        faulthandler.disable()  # pytest's dump of the deliberate crash is noise here
        os.kill(os.getpid(), signal.SIGSEGV)

    monkeypatch.setattr("minari.create_dataset_from_buffers", crash)
    monkeypatch.setattr(demos, "_fork_is_safe", lambda: True)  # the child sees the patch
    with pytest.raises(demos.DatasetWriteError, match="died .signal SIGSEGV. without a report"):
        demos.generate(_cfg())
    assert not (root / "arm" / "fault-v0").exists() and _leftovers(root) == []


# ---------------------------------------------------------------------- orphans
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    """Running (not gone, not a zombie waiting for a reaper)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("delay", [0.0, 1.5], ids=["starting", "busy"])
def test_workers_exit_when_the_parent_is_killed(root: Path, delay: float) -> None:
    env = {**os.environ, "MINARI_DATASETS_PATH": str(root)}
    cmd = [sys.executable, "-m", "arm_env.train.demos", "--episodes", "200", "--horizon",
           "0.2", "--workers", "2", "--no-progress", "--search", "single"]
    parent = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 30
        workers: list[int] = []
        while time.monotonic() < deadline:
            kids = _children(parent.pid)
            workers = [k for k in kids if "spawn_main" in
                       Path(f"/proc/{k}/cmdline").read_text(errors="replace")]
            if len(workers) == 2:
                break
            assert parent.poll() is None, "demos ended before its workers started"
            time.sleep(0.05)
        assert len(workers) == 2, "no two workers appeared"
        time.sleep(delay)
        kids = _children(parent.pid)  # the workers and multiprocessing's resource tracker
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 15  # a starting worker exits once its imports end
        while time.monotonic() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.1)
        survivors = [k for k in kids if _alive(k)]
        assert survivors == [], f"processes left running after kill -9 of demos: {survivors}"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for k in kids:  # never leave them behind, whatever the outcome
            if _alive(k):
                os.kill(k, signal.SIGKILL)


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_the_writer_exits_when_the_parent_is_killed(root: Path) -> None:
    """The process writing the HDF5 file (here held in a slow write) ends with its parent."""
    code = textwrap.dedent(f"""
        import time
        import minari
        from arm_env.train import demos

        def slow(*args, **kwargs):
            time.sleep(60)

        minari.create_dataset_from_buffers = slow
        demos.main({["--episodes", "1", "--dataset-id", "arm/fault-v0"] + TINY!r})
        """)
    env = {**os.environ, "MINARI_DATASETS_PATH": str(root)}
    parent = subprocess.Popen([sys.executable, "-c", code], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not kids:
            assert parent.poll() is None, "demos ended before its writer started"
            time.sleep(0.05)
            kids = _children(parent.pid)
        assert kids, "no writer process appeared"
        time.sleep(0.3)  # the writer is running (forked: at once)
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.05)
        assert [k for k in kids if _alive(k)] == []
        assert not (root / "arm" / "fault-v0").exists()
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        for k in kids:
            if _alive(k):
                os.kill(k, signal.SIGKILL)
