"""Clean process trees: the synthetic generator's worker pool dies with its parent.

Before: killing ``prepare.py data=synthetic`` (or any caller of ``SyntheticTownGenerator.generate``) left
its spawned workers running; they kept writing into the dataset for seconds and stayed alive until killed
by hand. After: SIGTERM and SIGINT stop the pool before the parent exits (no worker left, no temporary
file left), and a SIGKILLed parent's workers are ended by the kernel (``PR_SET_PDEATHSIG``) at once.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tinydata import REPO

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; PR_SET_PDEATHSIG is Linux's")

# a generation that runs for far longer than the test waits (6 traversals, dense camera), 2 workers
SCRIPT = """
import sys
from minklocpp.data.synthetic import CameraConfig, LidarConfig, SyntheticTownGenerator, TownConfig

if __name__ == "__main__":
    gen = SyntheticTownGenerator(
        seed=3, conditions=["day", "night", "rain", "snow", "overcast", "day"], num_points=1024, workers=2,
        test_regions=[[5735000.0, 619720.0, 40.0]], val_regions=[[5734860.0, 619870.0, 30.0]],
        town=TownConfig(block_widths_m=[90.0, 80.0], block_heights_m=[80.0, 70.0], route_map=["#.", "##"]),
        lidar=LidarConfig(scan_spacing_m=0.6, beams_per_side=24),
        camera=CameraConfig(image_size=(24, 32), frame_rate_hz=10.0))
    gen.generate(sys.argv[1], sys.argv[2], progress=False)
"""


def _children(pid: int) -> set[int]:
    """The live processes whose parent is ``pid`` (from /proc)."""
    out = set()
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _files(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_size for p in sorted(root.rglob("*")) if p.is_file()}


def _wait(predicate, timeout: float, step: float = 0.05) -> bool:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=["SIGTERM", "SIGINT", "SIGKILL"])
def test_killing_the_generator_ends_its_workers_and_their_writes(tmp_path, sig):
    script = tmp_path / "generate.py"
    script.write_text(SCRIPT)
    out = tmp_path / "out"
    env = {
        **os.environ,
        "OMP_NUM_THREADS": "1",
        "PYTHONPATH": os.pathsep.join([str(REPO / "src"), os.environ.get("PYTHONPATH", "")]),
    }
    proc = subprocess.Popen(
        [sys.executable, str(script), str(out / "benchmark"), str(out / "images")],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    workers: set[int] = set()
    try:
        # both workers started and the first files are written: the pool is busy mid-dataset
        def busy() -> bool:
            return len(_children(proc.pid)) >= 2 and any(out.rglob("*.png")) and any(out.rglob("*.bin"))

        assert _wait(busy, 120), "the generator wrote nothing in 120 s"
        workers = _children(proc.pid)
        proc.send_signal(sig)
        proc.wait(timeout=30)
        assert _wait(lambda: not any(_alive(w) for w in workers), 10), (
            f"workers {[w for w in workers if _alive(w)]} outlived their parent (killed by {sig.name})"
        )
        after = _files(out)
        time.sleep(1.5)
        assert _files(out) == after  # nothing writes into the dataset any more
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in workers:  # a failing run must not leave its orphans behind either
            if _alive(w):
                os.kill(w, signal.SIGKILL)
    stderr = proc.stderr.read() if proc.stderr is not None else ""
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        # the parent stopped the pool itself: exit status of the signal; a worker stopped mid-write may leave its
        # temporary file (named with its PID), which the next generation removes (the test below)
        if sig == signal.SIGTERM:
            assert proc.returncode == 128 + signal.SIGTERM, stderr[-2000:]
        else:
            # an uncaught KeyboardInterrupt exits by SIGINT; one that lands during the pool's own clean-up can end
            # the interpreter with status 1 after its traceback (seen under load): either way, an interrupt
            interrupted = proc.returncode in (-signal.SIGINT, 128 + signal.SIGINT) or (
                proc.returncode == 1 and "KeyboardInterrupt" in stderr
            )
            assert interrupted, f"exit {proc.returncode}: {stderr[-2000:]}"
        leftovers = [Path(p).name for p in after if p.endswith(".tmp")]
        assert all(int(name.split(".")[-3]) in workers for name in leftovers), (leftovers, workers)
        assert len(leftovers) <= len(workers)  # at most one half-written file per worker
    assert not (out / "benchmark" / "synthetic.json").exists()  # an interrupted dataset is never marked complete


def test_a_rerun_removes_what_a_killed_writer_left(tmp_path):
    """A SIGKILLed worker cannot remove its temporary file; the next generation of that folder does, and
    keeps every other file (the user's included)."""
    from minklocpp.data.synthetic.generator import _remove_stale

    folder = tmp_path / "pointcloud_20m"
    folder.mkdir()
    keep = {"1400000000000000.bin"}
    (folder / "1400000000000000.bin").write_bytes(b"kept")
    (folder / ".1400000000000001.bin.4242.9f3a01bc.tmp").write_bytes(b"half a clou")
    (folder / ".1400000000000002.png.17.00ff.tmp").write_bytes(b"half an imag")
    (folder / "1400000000000003.bin").write_bytes(b"stale: not produced by this config")
    (folder / "notes.txt").write_text("the user's")
    (folder / ".notes.txt.tmp").write_text("not a generator name")
    _remove_stale(folder, keep)
    assert sorted(p.name for p in folder.iterdir()) == [".notes.txt.tmp", "1400000000000000.bin", "notes.txt"]
