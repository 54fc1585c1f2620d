"""The plateau line of a converged table: per row, the seeds whose validation AR@1 gained at most 1 point over
the last 20 % of their epochs, each seed's gain computed by hand."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from minklocpp.reporting.report import plateau_line
from minklocpp.reporting.runs import Run


def _run(seed: int, modality: str, curve: list[float]) -> Run:
    cfg = OmegaConf.create({"seed": seed, "modality": {"name": modality}, "ablation": {"table": "modality_converged"}})
    return Run(
        Path(f"runs/{modality}_s{seed}"),
        cfg,
        {"dataset": "synthetic"},
        None,
        [{"epoch": i, "val": {"ar1": v}} for i, v in enumerate(curve)],
    )


def test_the_plateau_line_counts_the_seeds_that_stopped_learning():
    flat = [10.0 * i for i in range(8)] + [70.0, 70.5]  # 10 epochs: the last 2 gain 0.5 over the best before
    rising = [10.0 * i for i in range(8)] + [70.0, 73.0]  # the last 2 gain 3.0
    early = [80.0] + [60.0] * 9  # the best came first: gain 0
    line = plateau_line(
        "modality_converged", [_run(1, "cloud", flat), _run(2, "cloud", rising), _run(1, "image", early)]
    )
    assert "3D 1 of 2 (seed 1: +0.5, seed 2: +3.0)" in line
    assert "RGB 1 of 1 (seed 1: +0.0)" in line


def test_runs_without_enough_history_give_no_line():
    assert plateau_line("modality_converged", [_run(1, "cloud", [1.0, 2.0])]) == ""
