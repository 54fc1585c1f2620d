"""Fixtures shared by the run-side reliability cases (output guard, refused launch, resume, checkpoints, safe load)."""

from __future__ import annotations

from pathlib import Path

import pytest

from run_helpers import finished_run, prepare_work
from tinyrun import once, session_root


@pytest.fixture(scope="session")
def work(tiny_pnv, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder per session for every run-side case, shared by the pytest-xdist workers (its prepared tiny data,
    and the finished and the killed run of run_helpers, each trained once per session; tests copy a run before
    changing it)."""
    return once(session_root(tmp_path_factory), "run_work", lambda folder: prepare_work(tiny_pnv, folder))


@pytest.fixture(scope="module")
def trained(tiny_pnv, work) -> Path:
    """A finished training run (checkpoints, results.json, descriptors.npz, TensorBoard, .hydra)."""
    return finished_run(tiny_pnv, work)
