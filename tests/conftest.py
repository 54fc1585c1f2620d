"""Shared fixtures: a tiny dataset in the PointNetVLAD layout written by hand."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tinydata import REPO, TEST_REGIONS, VAL_REGIONS, write_tiny_pnv
from tinyrun import run_script, tiny_overrides

# one log folder per pytest-xdist worker: `ckpt_path=last` looks for the newest run under it
os.environ.setdefault("MINKLOCPP_LOGS", str(REPO / ".pytest_logs" / os.environ.get("PYTEST_XDIST_WORKER", "main")))


@pytest.fixture(scope="session")
def tiny_pnv(tmp_path_factory: pytest.TempPathFactory) -> dict:
    return write_tiny_pnv(tmp_path_factory.mktemp("tiny_pnv"))


@pytest.fixture
def tiny_benchmark(tiny_pnv: dict, tmp_path: Path):
    """A PNVBenchmark over the tiny dataset with test / val squares on the route, prepared into tmp_path."""
    from minklocpp.data.benchmark import PNVBenchmark

    return PNVBenchmark(
        root=str(tiny_pnv["root"]),
        image_root=str(tiny_pnv["image_root"]),
        prepared_dir=str(tmp_path / "prepared"),
        index_path=str(tmp_path / "prepared" / "lidar2image_ndx.pickle"),
        test_regions=TEST_REGIONS,
        val_regions=VAL_REGIONS,
    )


@pytest.fixture(scope="session")
def trained_run(tiny_pnv, tmp_path_factory):
    """Two short epochs of the multimodal model on the tiny dataset; returns the run directory."""
    tmp = tmp_path_factory.mktemp("trained")
    run = tmp / "run"
    proc = run_script("train.py", tiny_overrides(tiny_pnv, tmp, run) + ["trainer.max_epochs=2", "scheduler.milestones=[1]"])
    assert proc.returncode == 0, proc.stderr[-4000:]
    return tmp, run, proc


@pytest.fixture(scope="session")
def trained_index(trained_run, tiny_pnv):
    """index.py of ``trained_run``'s selected checkpoint (read it; copy it to change it); returns the index
    folder and the checkpoint (absolute path string)."""
    tmp, run, _ = trained_run
    out = tmp / "index"
    ckpt = str(run / json.loads((run / "results.json").read_text())["checkpoint"])  # relative to the run dir
    proc = run_script("index.py", tiny_overrides(tiny_pnv, tmp, tmp / "index_run", data_only=True) + [f"ckpt_path={ckpt}", f"out={out}"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, ckpt


@pytest.fixture(scope="session")
def robust_eval(trained_run, tiny_pnv):
    """eval.py of ``trained_run``'s selected checkpoint with every corruption (the clean test too); returns
    its run directory and the process."""
    tmp, run, _ = trained_run
    res = json.loads((run / "results.json").read_text())
    out = tmp / "robust"
    proc = run_script("eval.py", tiny_overrides(tiny_pnv, tmp, out) + [f"ckpt_path={run / res['checkpoint']}", "eval.corruptions=[all]"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, proc


