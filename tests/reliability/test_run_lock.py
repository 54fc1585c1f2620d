"""One process per run directory: a second live run is refused at start (two sweeps started in the same
second share Hydra's folder), a lock left by a dead process or another host is taken over, and a run
releases its lock when it ends."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from minklocpp.run_dir import RunDir, RunDirError
from run_helpers import failed, finished_run, refused_here
from tinyrun import tiny_overrides


def _write_lock(run_dir: Path, pid: int, host: str | None = None) -> Path:
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = run_dir / RunDir.LOCK
    lock.write_text(json.dumps({"pid": pid, "host": host or socket.gethostname()}))
    return lock


@pytest.fixture
def live_pid():
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    yield proc.pid
    proc.kill()
    proc.wait()


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_live_holder_is_refused_and_its_lock_kept(tmp_path, live_pid):
    lock = _write_lock(tmp_path / "run", live_pid)
    with pytest.raises(RunDirError, match=f"in use by process {live_pid}.*hydra.sweep.dir"):
        RunDir(tmp_path / "run").claim()
    assert json.loads(lock.read_text())["pid"] == live_pid


def test_a_dead_or_foreign_holder_is_taken_over_and_release_removes_only_our_lock(tmp_path):
    import os

    for holder in ({"pid": _dead_pid()}, {"pid": os.getpid(), "host": "another-node"}):
        run_dir = tmp_path / str(len(list(tmp_path.iterdir())))
        lock = _write_lock(run_dir, **holder)
        claim = RunDir(run_dir).claim()
        assert json.loads(lock.read_text()) == {"pid": os.getpid(), "host": socket.gethostname()}
        claim.release()
        assert not lock.exists()
    # a lock rewritten by someone else after ours is not ours to remove
    with RunDir(tmp_path / "mine").claim() as claim:
        _write_lock(tmp_path / "mine", _dead_pid())
    assert (tmp_path / "mine" / RunDir.LOCK).exists() and not claim.held


def test_a_second_run_into_a_held_directory_fails_at_start_and_writes_nothing(tiny_pnv, tmp_path, live_pid):
    run_dir = tmp_path / "shared"
    _write_lock(run_dir, live_pid)
    out = failed(refused_here("train.py", tiny_overrides(tiny_pnv, tmp_path, run_dir) + ["trainer.max_epochs=1"]))
    assert f"is in use by process {live_pid}" in out
    assert not (run_dir / "checkpoints").exists() and not (run_dir / RunDir.RESULTS).exists()


def test_a_finished_run_leaves_no_lock(tiny_pnv, work):
    run_dir = finished_run(tiny_pnv, work)  # the session's finished run (trained once, run_helpers)
    assert (run_dir / RunDir.RESULTS).is_file() and not (run_dir / RunDir.LOCK).exists()
