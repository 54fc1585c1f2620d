"""The GPU check's skip path: on a machine without CUDA (or without PyTorch) benchmarks/gpu.py says it
skipped, prints one JSON object saying so, and exits 0."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tinydata import REPO

SCRIPT = REPO / "benchmarks" / "gpu.py"


def _run(args: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120, cwd=REPO, env=env)


def test_skips_without_cuda() -> None:
    env = {**os.environ, "CUDA_VISIBLE_DEVICES": ""}  # hides any GPU, so this is the CPU path everywhere
    proc = _run([str(SCRIPT)], env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "skipped: no CUDA"
    assert json.loads(lines[-1])["skipped"] == "no CUDA"


def test_skips_without_pytorch() -> None:
    code = (
        "import sys, runpy; sys.modules['torch'] = None; sys.argv = [sys.argv[1]]; "
        "runpy.run_path(sys.argv[0], run_name='__main__')"
    )
    proc = _run(["-c", code, str(SCRIPT)], dict(os.environ))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith("skipped: no PyTorch")
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"benchmark": "gpu", "skipped": "no PyTorch"}
