"""A SIGKILLed ``data=custom`` prepare does not block the next one.

Before: the killed prepare's ``<prepared_dir>/.staging-<pid>/`` stayed, and every rerun (``force=true``
included) stopped with "holds files minklocpp prepare did not write". After: the staging folder carries a
marker naming its process (host, PID, boot id, start time); the next prepare removes the folders of
processes that have ended and prepares normally, and refuses (naming the folder) only one a live prepare owns.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from customdata import write_two_runs
from minklocpp.data.benchmark.base import MANIFEST
from minklocpp.data.benchmark.custom import CustomBenchmark
from minklocpp.data.custom.staging import STAGING_MARKER, clean_staging
from minklocpp.data.custom.readers import CsvPoses
from minklocpp.data.custom.submaps import CloudPipeline
from minklocpp.io import process_identity
from tinydata import REPO

# prepare, SIGKILLed by itself while the 5th submap is built (the staging folder holds 4)
KILLED = """
import os, signal, sys
from minklocpp.data.benchmark.custom import CustomBenchmark
from minklocpp.data.custom.readers import CsvPoses
from minklocpp.data.custom.submaps import CloudPipeline

built = []
real = CustomBenchmark.make_submap

def make_submap(self, *args):
    if len(built) == 4:
        os.kill(os.getpid(), signal.SIGKILL)
    built.append(1)
    return real(self, *args)

CustomBenchmark.make_submap = make_submap
CustomBenchmark(root=sys.argv[1], prepared_dir=sys.argv[2], poses=CsvPoses(), test_regions=[], train_runs=[],
                pipeline=CloudPipeline(num_points=64, ground_removal=False, min_range=0.0)).prepare(progress=False)
"""


def _bench(raw: Path, prep: Path) -> CustomBenchmark:
    return CustomBenchmark(
        root=str(raw),
        prepared_dir=str(prep),
        poses=CsvPoses(),
        test_regions=[],
        train_runs=[],
        pipeline=CloudPipeline(num_points=64, ground_removal=False, min_range=0.0),
    )


def _killed_prepare(raw: Path, prep: Path, tmp: Path) -> Path:
    script = tmp / "killed.py"
    script.write_text(KILLED)
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "OMP_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, str(script), str(raw), str(prep)], capture_output=True, text=True, env=env, timeout=300
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr[-3000:]
    (staging,) = prep.glob(".staging-*")
    assert json.loads((staging / STAGING_MARKER).read_text())["pid"] == int(staging.name.split("-")[1])
    assert len(list(staging.rglob("*.bin"))) == 4 and not (prep / MANIFEST).exists()
    return staging


@pytest.fixture(scope="module")
def raw(tmp_path_factory: pytest.TempPathFactory) -> Path:
    raw = tmp_path_factory.mktemp("custom") / "raw"
    write_two_runs(raw, length=20.0)
    return raw


@pytest.mark.parametrize("force", [False, True], ids=["rerun", "force"])
def test_a_killed_prepares_staging_folder_is_removed_by_the_next_prepare(raw, tmp_path, force):
    prep = tmp_path / "prep"
    staging = _killed_prepare(raw, prep, tmp_path)
    summary = _bench(raw, prep).prepare(force=force, progress=False)
    assert not staging.exists() and not list(prep.glob(".staging-*"))
    assert json.loads((prep / MANIFEST).read_text())["complete"] is True
    assert len(list((prep / "custom").rglob("*.bin"))) == summary["submaps"] == sum(summary["runs"].values())


def test_a_live_prepares_staging_folder_is_refused_by_name_and_kept(raw, tmp_path):
    prep = tmp_path / "prep"
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        staging = prep / f".staging-{live.pid}"
        staging.mkdir(parents=True)
        (staging / STAGING_MARKER).write_text(json.dumps(process_identity(live.pid)))
        (staging / "half.bin").write_bytes(b"\0" * 24)
        why = rf"{staging}: a prepare \(pid {live.pid} on host .*\) is preparing this folder now"
        with pytest.raises(FileExistsError, match=why):
            _bench(raw, prep).prepare(progress=False)
        assert sorted(p.name for p in prep.rglob("*")) == sorted([staging.name, STAGING_MARKER, "half.bin"])
    finally:
        live.kill()
        live.wait()
    # its process ended (killed): the folder is a leftover now
    assert clean_staging(prep) == [staging] and not staging.exists()


def test_a_markerless_staging_folder_is_removed_only_when_it_is_recognisably_a_dead_prepares(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    old = tmp_path / f".staging-{dead.pid}"  # the scheme of a prepare killed before the marker existed
    (old / "custom" / "run0" / "submaps").mkdir(parents=True)
    (old / "custom" / "run0" / "submaps" / "100000000.bin").write_bytes(b"\0" * 24)
    foreign = tmp_path / f".staging-{dead.pid + 1}"  # same name scheme, a file prepare never writes
    foreign.mkdir()
    (foreign / "thesis.txt").write_text("not a submap")
    mine = tmp_path / f".staging-{os.getpid()}"  # this process is alive
    (mine / "x").mkdir(parents=True)
    (mine / "x" / "1.bin").write_bytes(b"\0" * 24)
    assert clean_staging(tmp_path) == [old]
    assert (foreign / "thesis.txt").read_text() == "not a submap" and (mine / "x" / "1.bin").is_file()


def test_temporary_files_of_a_killed_writer_are_removed_and_a_live_ones_kept(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "images" / "run0").mkdir(parents=True)
    stale = [
        tmp_path / f".training_queries.pickle.{dead.pid}.0a1b2c3d.tmp",
        tmp_path / "images" / "run0" / f".1400000000000000.png.{dead.pid}.ffffffff.tmp",
    ]
    live = tmp_path / f".custom_evaluation_query.pickle.{os.getpid()}.0a1b2c3d.tmp"
    other = tmp_path / ".notes.tmp"  # not an atomic-write name
    for f in [*stale, live, other]:
        f.write_bytes(b"half")
    assert sorted(clean_staging(tmp_path)) == sorted(stale)
    assert live.is_file() and other.is_file() and not any(f.exists() for f in stale)
