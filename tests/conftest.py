"""Shared fixtures: a tiny dataset in the PointNetVLAD layout written by hand, and one tiny trained run (with its
place index and its robustness evaluation) per test session. The session fixtures are built once for all the
pytest-xdist workers of a run (``tinyrun.once``): read them, copy them to change them."""

from __future__ import annotations

import json
import os
from pathlib import Path

# Before torch loads OpenMP: idle OpenMP threads sleep instead of spinning. The tests that pin 2 threads
# share 2 cores with the other pytest-xdist worker, where spinning threads wait on descheduled ones:
# test_overfit_one_batch[2] took 207 s beside two busy processes, 26 s with this (its loss trajectory depends
# on the thread count, not on how idle threads wait).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import pytest

from tinydata import REPO, TEST_REGIONS, VAL_REGIONS, write_tiny_pnv
from tinyrun import load_process, once, run_script, save_process, session_root, tiny_overrides

# one log folder per pytest-xdist worker: `ckpt_path=last` looks for the newest run under it
os.environ.setdefault("MINKLOCPP_LOGS", str(REPO / ".pytest_logs" / os.environ.get("PYTEST_XDIST_WORKER", "main")))

# The files whose tests take longest (the suite's --durations on an idle 2-core machine, commit 2850e8b), run
# first: pytest-xdist (--dist loadfile) hands out files in collection order, so long files left to the end keep
# one worker busy while the other has nothing left. A file not named keeps its place after these.
LONG_FILES = [
    "tests/data/test_custom_dataset.py",
    "tests/training/test_train_runs.py",
    "tests/reliability/test_run_study.py",
    "tests/test_configs.py",
    "tests/reliability/test_non_finite.py",
    "tests/evaluation/test_refined_protocol.py",
    "tests/reliability/test_optuna_restart.py",
    "tests/data/test_quantize.py",
    "tests/evaluation/test_conditions_run.py",
    "tests/reporting/test_archive.py",
    "tests/training/test_tensorboard.py",
    "tests/test_localization.py",
    "tests/reporting/test_plan_configs.py",
    "tests/training/test_v2_recipe_runs.py",
    "tests/test_sweeps_report.py",
    "tests/reliability/test_run_checkpoints.py",
    "tests/reliability/test_run_resume.py",
    "tests/reliability/test_output_guard.py",
    "tests/training/test_loader_workers.py",
    "tests/sparse/test_fused_threads.py",
]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Long files first (LONG_FILES, in that order); the order within a file and of the other files is kept."""
    rank = {name: i for i, name in enumerate(LONG_FILES)}
    root = Path(str(config.rootpath))
    items.sort(key=lambda item: rank.get(Path(str(item.path)).relative_to(root).as_posix(), len(rank)))


@pytest.fixture(scope="session")
def tiny_pnv(tmp_path_factory: pytest.TempPathFactory) -> dict:
    def build(folder: Path) -> None:
        (folder / "data").mkdir(parents=True)
        info = write_tiny_pnv(folder / "data")
        (folder / "info.json").write_text(
            json.dumps({k: str(v) if isinstance(v, Path) else v for k, v in info.items()})
        )

    info = json.loads((once(session_root(tmp_path_factory), "tiny_pnv", build) / "info.json").read_text())
    return {**info, "root": Path(info["root"]), "image_root": Path(info["image_root"])}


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
    """Two short epochs of the multimodal model on the tiny dataset; returns its folder (the prepared data, the
    logs), the run directory and the training process."""

    def build(tmp: Path) -> None:
        tmp.mkdir()
        proc = run_script(
            "train.py",
            tiny_overrides(tiny_pnv, tmp, tmp / "run") + ["trainer.max_epochs=2", "scheduler.milestones=[1]"],
        )
        assert proc.returncode == 0, proc.stderr[-4000:]
        save_process(proc, tmp / "train_process.json")

    tmp = once(session_root(tmp_path_factory), "trained", build)
    return tmp, tmp / "run", load_process(tmp / "train_process.json")


@pytest.fixture(scope="session")
def trained_index(trained_run, tiny_pnv, tmp_path_factory):
    """index.py of ``trained_run``'s selected checkpoint (read it; copy it to change it); returns the index
    folder and the checkpoint (absolute path string)."""
    tmp, run, _ = trained_run
    ckpt = str(run / json.loads((run / "results.json").read_text())["checkpoint"])  # relative to the run dir

    def build(folder: Path) -> None:
        folder.mkdir()
        proc = run_script(
            "index.py",
            tiny_overrides(tiny_pnv, tmp, folder / "index_run", data_only=True)
            + [f"ckpt_path={ckpt}", f"out={folder / 'index'}"],
        )
        assert proc.returncode == 0, proc.stderr[-3000:]

    return once(session_root(tmp_path_factory), "trained_index", build) / "index", ckpt


@pytest.fixture(scope="session")
def robust_eval(trained_run, tiny_pnv, tmp_path_factory):
    """eval.py of ``trained_run``'s selected checkpoint with every corruption (the clean test too); returns
    its run directory and the process."""
    tmp, run, _ = trained_run
    res = json.loads((run / "results.json").read_text())

    def build(folder: Path) -> None:
        folder.mkdir()
        proc = run_script(
            "eval.py",
            tiny_overrides(tiny_pnv, tmp, folder / "robust")
            + [f"ckpt_path={run / res['checkpoint']}", "eval.corruptions=[all]"],
        )
        assert proc.returncode == 0, proc.stderr[-3000:]
        save_process(proc, folder / "eval_process.json")

    folder = once(session_root(tmp_path_factory), "robust_eval", build)
    return folder / "robust", load_process(folder / "eval_process.json")
