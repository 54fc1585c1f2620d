"""The refined protocol's table on the generated towns (reporting/towns.py), from hand-made run summaries."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from minklocpp.reporting.report import report
from minklocpp.reporting.runs import Run
from minklocpp.reporting.towns import split_towns, towns_table


def _eval(dataset: str, ckpt: str, ar1: float, ar1p: float) -> Run:
    res = {
        "dataset": dataset,
        "checkpoint": ckpt,
        "primary": "cloud",
        "cloud": {"ar1": ar1, "ar1p": ar1p, "num_queries": 10},
    }
    return Run(Path(f"/runs/eval_{dataset}_{ar1}"), OmegaConf.create({"task_name": "eval", "ckpt_path": ckpt}), res)


def _baseline(dataset: str, ar1: float, tuned: str | None) -> Run:
    res = {
        "dataset": dataset,
        "eval_set": "test",
        "checkpoint": None,
        "primary": "cloud",
        "baseline": {"name": "scan_context", "params": {}, "tuned_on": tuned, "tuning": []},
        "cloud": {"ar1": ar1, "ar1p": ar1 + 5, "num_queries": 10},
    }
    return Run(Path(f"/runs/base_{dataset}_{tuned}"), OmegaConf.create({"task_name": "baseline"}), res)


CKPT = "logs/plans/modality_converged/3d_s1/checkpoints/epoch045.ckpt"


def test_split_and_table():
    runs = [
        _eval("synthetic", CKPT, 80.0, 90.0),
        _eval("synthetic_campus", CKPT, 60.0, 70.0),
        _eval("synthetic_business", CKPT, 50.0, 65.0),
        _eval("synthetic", "other/checkpoints/x.ckpt", 70.0, 80.0),
        _baseline("synthetic_campus", 30.0, None),
        _baseline("synthetic", 40.0, None),
        _baseline("synthetic", 45.0, "val"),
    ]
    towns, others = split_towns(runs)
    assert [r.path.name for r in others] == [
        "eval_synthetic_70.0",
        "base_synthetic_val",
    ]  # never evaluated on a town; tuned
    table = towns_table(towns)
    lines = table.splitlines()
    assert lines[0] == (
        "| method | trained on | synthetic AR@1 / AR@1% | campus AR@1 / AR@1% | business AR@1 / AR@1% "
        "| gap AR@1 (trained − unseen) |"
    )
    assert lines[2] == "| 3d_s1 (cloud) | synthetic | 80.0 / 90.0 | 60.0 / 70.0 | 50.0 / 65.0 | +25.0 |"
    assert lines[3] == "| scan_context (cloud), training-free | — | 40.0 / 45.0 | 30.0 / 35.0 | — | — |"
    assert split_towns(others) == ([], others)  # without a town's evaluation nothing is taken


def test_report_draws_the_towns_table_last():
    runs = [
        _eval("synthetic", CKPT, 80.0, 90.0),
        _eval("synthetic_residential", CKPT, 55.0, 70.0),
        _baseline("synthetic_residential", 30.0, None),
    ]
    text = report(runs, [])
    assert text.rstrip().splitlines()[-1].startswith("AR@1 / AR@1% (%) on each town's test set")
    assert "| 3d_s1 (cloud) | synthetic | 80.0 / 90.0 | 55.0 / 70.0 | +25.0 |" in text
    assert "### Runs" not in text
