"""Fixtures shared by the output-guard and refused-launch cases (test_output_guard.py, test_refused_launch.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from run_helpers import finished_run


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder per session for these cases, so that run_helpers builds the finished run once."""
    path = tmp_path_factory.getbasetemp() / "guard_work"
    path.mkdir(exist_ok=True)
    return path


@pytest.fixture(scope="module")
def trained(tiny_pnv, work) -> Path:
    """A finished training run (checkpoints, results.json, descriptors.npz, TensorBoard, .hydra)."""
    return finished_run(tiny_pnv, work)
