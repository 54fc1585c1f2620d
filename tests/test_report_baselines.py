"""report.py: training-free baselines below every table of their dataset and test set, the learning-study
table and its curves, on hand-made run directories."""

from __future__ import annotations

import json

import pytest

from test_sweeps_report import _fake_run, _res


def _baseline(
    root, name: str, head: str, ar1: float, num_queries: int = 100, dataset: str = "synthetic", val: float = 20.0
):
    res = {
        "dataset": dataset,
        "eval_set": "test",
        "primary": head,
        head: {"ar1": ar1, "ar1p": ar1 + 5, "num_queries": num_queries},
        "baseline": {
            "name": name,
            "params": {"cells": 8},
            "tuning": [{"params": {"cells": 8}, "val_ar1": val, "val_ar1p": val}],
        },
    }
    return _fake_run(root, f"b_{name}_{dataset}_{num_queries}", {}, res)


def _learned(root, name: str, modality: str, ar1: float, table: str = "modality", history=None, lever=None):
    res = _res(ar1, ar1 + 10, {"multimodal": "fused"}.get(modality, modality))
    res[res["primary"]]["num_queries"] = 100
    cfg = {"ablation": {"table": table}, "modality": {"name": modality}}
    if lever:
        cfg["lever"] = lever
    run = _fake_run(root, name, cfg, res)
    if history:
        (run / "history.json").write_text(json.dumps({"epochs": history}))
    return run


def test_modality_table_has_the_best_baseline_beside_each_learned_row(tmp_path):
    from minklocpp.reporting.report import report
    from minklocpp.reporting.runs import find_runs

    _learned(tmp_path, "rgb", "image", 50.0)
    _learned(tmp_path, "pc", "cloud", 40.0)
    _baseline(tmp_path, "tiny_image", "image", 20.0)
    _baseline(tmp_path, "hog", "image", 27.0)
    _baseline(tmp_path, "bev_grid", "cloud", 30.0)
    _baseline(tmp_path, "other_set", "cloud", 99.0, num_queries=7)  # another test set: never shown
    _baseline(tmp_path, "other_data", "cloud", 98.0, dataset="oxford")
    text = report(find_runs([tmp_path]))
    table = text.split("### Modalities")[1]
    # no multimodal runs: nothing to pair the unimodal rows with; the fakes hold no per-query hits
    assert "| RGB | 60.0 | 50.0 | — | 1 |" in table
    assert "| RGB, training-free (hog) | 32.0 | 27.0 | learned − this: — (no per-query hits) | — |" in table
    assert "| 3D, training-free (bev_grid) | 35.0 | 30.0 | learned − this: — (no per-query hits) | — |" in table
    assert "hog (best)" in table and "| tiny_image | image | 20.0 |" in table
    assert "99.0" not in table and "98.0" not in table


def test_learning_table_and_curves(tmp_path):
    from minklocpp.reporting.plots import write_plots
    from minklocpp.reporting.report import plateau_gain, report
    from minklocpp.reporting.runs import find_runs

    rising = [
        {"epoch": e, "batch_size": 16, "seconds": 60.0, "val": {"ar1": 10.0 + 2 * e, "ar1_fused": 10.0 + 2 * e}}
        for e in range(10)
    ]
    flat = [
        {
            "epoch": e,
            "batch_size": 16 if e < 5 else 22,
            "seconds": 30.0,
            "val": {"ar1": min(10.0 + 5 * e, 30.0), "ar1_fused": 30.0},
        }
        for e in range(10)
    ]
    _learned(tmp_path, "a", "multimodal", 35.0, "learning", rising, {"name": "default", "changes": "nothing"})
    _learned(tmp_path, "b", "multimodal", 45.0, "learning", flat, {"name": "image_window", "changes": "window"})
    _baseline(tmp_path, "fused", "fused", 41.0, val=33.0)
    assert plateau_gain(rising) == 4.0  # best 28, best of the first 8 epochs 24
    assert plateau_gain(flat) == 0.0
    text = report(find_runs([tmp_path]))
    table = text.split("### Learning study")[1]
    assert "| default | nothing | 35.0 | — | — |" in table and "| 10.0 |" in table  # 10 minutes of training
    assert "| image_window | window | 45.0 |" in table and "| 22.0 |" in table  # last batch size
    assert "fused (best)" in table
    paths = write_plots(find_runs([tmp_path]), tmp_path / "figs")
    assert [p.name for p in paths] == ["learning_curves_synthetic.png"] and paths[0].stat().st_size > 10_000


def test_floor_table_beside_a_trained_model(tmp_path):
    from minklocpp.evaluation.protocol import RecallResult
    from minklocpp.reporting.report import floor_table

    def rr(ar1: float) -> RecallResult:
        return RecallResult(
            ar1=ar1,
            ar1p=ar1,
            recall_at_n=[ar1],
            num_pairs=2,
            num_queries=100,
            pair_ar1=None,
            pair_ar1p=None,
            pair_num_queries=None,
            average_similarity=0.0,
        )

    assert "no baseline run" in floor_table({"fused": rr(50.0)}, "synthetic", "test", tmp_path)
    _baseline(tmp_path / "baseline", "fused", "fused", 40.0)
    _baseline(tmp_path / "baseline", "bev_grid", "cloud", 25.0)
    text = floor_table({"fused": rr(50.0), "cloud": rr(20.0), "image": rr(10.0)}, "synthetic", "test", tmp_path)
    assert "fused        50.00   40.00   1.25x  fused" in text
    assert "cloud        20.00   25.00   0.80x  bev_grid" in text
    assert "image" not in text.split("\n", 1)[1]


def test_optuna_scatter_plots_every_trial_with_its_rank_correlation_and_the_floor(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from minklocpp.reporting.plots import optuna_scatter, write_plots
    from minklocpp.reporting.runs import find_runs

    # test AR@1 ranks the trials as the objective does, except the last two swap: rho = 1 - 6 * 2 / (4 * 15) = 0.8
    for k, (val, test) in enumerate([(20.0, 25.0), (30.0, 33.0), (40.0, 48.0), (50.0, 45.0)]):
        res = _res(test, test + 10)
        res["val_ar1_best"] = val
        _fake_run(
            tmp_path,
            f"t{k}",
            {"ablation": {"table": "optuna_loss_weights"}, "loss": {"alpha": 0.1 * k, "beta": 0.2}},
            res,
        )
    _baseline(tmp_path, "fused", "fused", 41.0)
    runs = find_runs([tmp_path])
    fig = optuna_scatter([r for r in runs if r.path.name.startswith("t")])
    ax = fig.axes[0]
    assert ax.get_title() == "4 trials, Spearman ρ = 0.80"
    assert sorted(map(tuple, ax.collections[0].get_offsets().tolist())) == [
        (20.0, 25.0),
        (30.0, 33.0),
        (40.0, 48.0),
        (50.0, 45.0),
    ]
    assert [t.get_text() for t in ax.texts][:2] == ["α 0.00, β 0.20", "α 0.10, β 0.20"]
    paths = write_plots(runs, tmp_path / "figs")
    assert [p.name for p in paths] == ["optuna_synthetic.png"] and paths[0].stat().st_size > 10_000
    with pytest.raises(ValueError, match="at least 2 trials"):
        optuna_scatter([r for r in runs if r.path.name == "t0"])
