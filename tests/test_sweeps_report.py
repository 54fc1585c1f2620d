"""Sweeps (Hydra multirun, Optuna), report.py on hand-made run directories, and the notebooks."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml

from tinydata import REPO
from tinyrun import run_hydra_main, run_main, run_script, tiny_overrides

# ----------------------------------------------------------------------------- report.py on fixture runs


def _fake_run(root: Path, name: str, config: dict, results: dict, diagnostics: dict | None = None) -> Path:
    run = root / name
    (run / ".hydra").mkdir(parents=True)
    base = {"paths": {"root_dir": ".", "output_dir": "x"}, "seed": config.pop("seed", 1)}
    (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump({**base, **config}))
    (run / "results.json").write_text(json.dumps(results))
    if diagnostics:
        (run / "diagnostics.json").write_text(json.dumps(diagnostics))
    return run


def _res(ar1: float, ar1p: float, primary: str = "fused", **other) -> dict:
    out = {"dataset": "synthetic", "primary": primary, primary: {"ar1": ar1, "ar1p": ar1p}}
    out.update({k: {"ar1": v, "ar1p": v} for k, v in other.items()})
    return out


def _diag(train: dict, val: dict, dominating: str | None) -> dict:
    return {"final": {"train": train, "val": val, "dominating": dominating, "gap": {}, "message": ""}, "epochs": []}


def test_report_tables_have_the_paper_shape_with_mean_and_std(tmp_path):
    from minklocpp.reporting.report import report
    from minklocpp.reporting.runs import find_runs

    cloud = {"pooling": {"_target_": "minklocpp.models.pooling.MAC"}}
    for seed, (a, b) in enumerate([(70.0, 80.0), (74.0, 84.0)]):
        _fake_run(
            tmp_path,
            f"pool3d{seed}",
            {"seed": seed, "ablation": {"table": "pooling"}, "modality": {"name": "cloud"}, "model": {"cloud": cloud}},
            _res(a, b, "cloud"),
        )
    netvlad_cg = {"_target_": "minklocpp.models.pooling.NetVLAD", "gating": True}
    _fake_run(
        tmp_path,
        "poolrgb",
        {"ablation": {"table": "pooling"}, "modality": {"name": "image"}, "model": {"image": {"pooling": netvlad_cg}}},
        _res(50.0, 60.0, "image"),
    )
    for seed, ar1 in enumerate([40.0, 44.0]):
        _fake_run(
            tmp_path,
            f"lw{seed}",
            {"seed": seed, "ablation": {"table": "loss_weights"}, "loss": {"alpha": 0.5, "beta": 0.0}},
            _res(ar1, 60.0, cloud=30.0 + 4 * seed),
            _diag({"cloud": 0.2, "image": 0.4}, {"cloud": 0.5, "image": 0.9}, "image"),
        )
    _fake_run(
        tmp_path,
        "lw_alpha0",
        {"ablation": {"table": "loss_weights"}, "loss": {"alpha": 0.0, "beta": 0.0}},
        _res(30.0, 50.0),
        _diag({"cloud": 0.9, "image": 0.9}, {"cloud": 1.0, "image": 1.0}, None),
    )
    add_fc = {"_target_": "minklocpp.models.fusion.AddFusion", "head": {"_target_": "minklocpp.models.fusion.FCHead"}}
    _fake_run(tmp_path, "agg", {"ablation": {"table": "aggregation"}, "model": {"fusion": add_fc}}, _res(33.0, 50.0))
    _fake_run(tmp_path, "plain", {}, _res(12.0, 20.0, cloud=10.0))
    text = report(find_runs([tmp_path]))
    pooling = text.split("### Pooling")[1].split("###")[0]
    assert "|  | MAC | NetVLAD-CG |" in pooling
    # 3D MAC: 70, 74 -> mean 72, std 2.83, 95 % t-interval 72 +- 12.706 * 2.83 / sqrt(2) = [46.6, 97.4]
    assert "| RGB | — | 50.0 |" in pooling and "| 3D | 72.0 ± 2.8 [46.6, 97.4] | — |" in pooling
    # no GeM runs: the paired table says there is no reference; these fakes have no per-query hits either
    assert "| 3D | — (no reference runs) | — |" in pooling
    lw = text.split("### Loss weights")[1].split("###")[0]
    # train cloud 20 %, image 40 %, diff +20; val 50 / 90, diff +40; AR@1 mean 42 ± 2.8 [16.6, 67.4]
    # (alpha 0.5, beta 0 is the paper's choice: the reference of the paired column)
    # unimodal heads: cloud 30 / 34 -> 32 ± 2.8; no image head in the results -> —; both runs name the image
    assert (
        "| 0.5 | 0 | 20.0 ± 0.0 | 40.0 ± 0.0 | 20.0 ± 0.0 | 50.0 ± 0.0 | 90.0 ± 0.0 | 40.0 ± 0.0 "
        "| 42.0 ± 2.8 [16.6, "
        "67.4] "
        "| reference | 32.0 ± 2.8 | — | RGB 2/2 | 2 |"
    ) in lw
    assert "| 0 | 0 |" in lw and "| none 1/1 | 1 |" in lw and "| 30.0 | — (no per-query hits) |" in lw
    assert "| Addition | 33.0 |" in text.split("### Aggregation")[1]
    assert "12.0 / 20.0" in text.split("### Runs")[1]


def test_report_script_errors_clearly(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, str(REPO / "src" / "report.py"), str(tmp_path / "nope")], capture_output=True, text=True
    )
    assert proc.returncode == 2 and "no such directory" in proc.stderr
    proc = run_main("report.py", [str(tmp_path)])  # in-process; the line above and the sweep test run the CLI
    assert proc.returncode == 1 and "no finished runs" in proc.stderr


def _epochs(train: list[dict], val: list[dict]) -> list[dict]:
    return [
        {"epoch": e, "train_active_fraction": t, "val_active_fraction": v} for e, (t, v) in enumerate(zip(train, val))
    ]


def test_active_triplet_plot_shows_the_seed_mean_per_epoch_and_the_verdicts(tmp_path):
    from minklocpp.reporting.plots import active_triplet_curves
    from minklocpp.reporting.runs import find_runs

    for seed, shift in enumerate([0.0, 0.1]):
        diag = _diag({"cloud": 0.9, "image": 0.5}, {"cloud": 1.0, "image": 1.0}, "image")
        diag["epochs"] = _epochs(
            [{"cloud": 0.9, "image": 0.8 - shift}, {"cloud": 0.9, "image": 0.6 - shift}],
            [{"cloud": 1.0, "image": 1.0}, {"cloud": 0.95, "image": 0.99}],
        )
        _fake_run(
            tmp_path,
            f"a0_{seed}",
            {"seed": seed, "ablation": {"table": "loss_weights"}, "loss": {"alpha": 0.0, "beta": 0.0}},
            _res(30.0, 40.0),
            diag,
        )
    diag = _diag({"cloud": 0.8, "image": 0.8}, {"cloud": 0.9, "image": 0.9}, None)
    diag["epochs"] = _epochs([{"cloud": 0.8, "image": 0.8}], [{"cloud": 0.9, "image": 0.9}])
    _fake_run(
        tmp_path,
        "a5",
        {"ablation": {"table": "loss_weights"}, "loss": {"alpha": 0.5, "beta": 0.0}},
        _res(35.0, 45.0),
        diag,
    )
    fig = active_triplet_curves(find_runs([tmp_path]))
    first, second = fig.axes[0], fig.axes[1]
    assert "α = 0," in first.get_title() and "RGB 2/2" in first.get_title() and "none 1/1" in second.get_title()
    lines = {ln.get_label(): ln for ln in first.get_lines()}
    assert list(lines["RGB (image) train"].get_ydata()) == pytest.approx([75.0, 55.0])  # mean of 80/70, 60/50
    assert list(lines["PC (cloud) val"].get_ydata()) == pytest.approx([100.0, 95.0])
    assert list(lines["RGB (image) train"].get_xdata()) == [0, 1] and len(second.get_lines()) == 4

    out = tmp_path / "figs"
    proc = run_main("report.py", [str(tmp_path), "--plots", str(out)])
    assert proc.returncode == 0, proc.stderr
    assert (out / "active_triplets_synthetic.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ----------------------------------------------------------------------------- sweeps


@pytest.mark.slow
def test_two_job_multirun_sweep_and_report(tiny_pnv, tmp_path):
    sweep_dir = tmp_path / "multirun"
    ov = tiny_overrides(tiny_pnv, tmp_path) + [
        "debug=fast_dev_run",
        f"hydra.sweep.dir={sweep_dir}",
        "hydra.sweeper.params.experiment='minklocrgb_gem,minkloc3d_gem'",
        "hydra.sweeper.params.seed=1",
    ]
    proc = run_script("train.py", ["-m", "--config-dir", str(REPO / "sweeps"), "+sweep=modality"] + ov, timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    results = sorted(sweep_dir.glob("*/results.json"))
    assert len(results) == 2
    rep = run_main("report.py", [str(sweep_dir)])  # in-process (tests/reporting/test_gallery.py runs its command line)
    assert rep.returncode == 0, rep.stderr
    assert "Modalities" in rep.stdout and "| RGB |" in rep.stdout and "| 3D |" in rep.stdout


@pytest.mark.slow
def test_optuna_two_trials_persist_and_resume(tiny_pnv, tmp_path):
    import optuna

    db = tmp_path / "study.db"
    ov = tiny_overrides(tiny_pnv, tmp_path) + [
        "hparams_search=loss_weights",
        "debug=fast_dev_run",
        f"hydra.sweeper.storage=sqlite:///{db}",
        f"hydra.sweep.dir={tmp_path / 'optuna'}",
    ]
    proc = run_script("train.py", ov + ["hydra.sweeper.n_trials=2"], timeout=900)
    assert proc.returncode == 0, proc.stderr[-4000:]
    best = yaml.safe_load((tmp_path / "optuna" / "optimization_results.yaml").read_text())
    a, b = best["best_params"]["loss.alpha"], best["best_params"]["loss.beta"]
    assert 0 <= a <= 1 and 0 <= b <= 1 - a + 1e-12
    study = optuna.load_study(study_name="minklocpp_loss_weights", storage=f"sqlite:///{db}")
    assert len(study.trials) == 2 and all(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
    assert all(t.params["loss.alpha"] + t.params["loss.beta"] <= 1 + 1e-12 for t in study.trials)
    # the same command continues the stored study: n_trials is the study's total
    # (in this process: the command ran above)
    proc = run_hydra_main("train.py", ov + ["hydra.sweeper.n_trials=3"])
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert len(optuna.load_study(study_name="minklocpp_loss_weights", storage=f"sqlite:///{db}").trials) == 3


# ----------------------------------------------------------------------------- notebooks


@pytest.mark.parametrize("name", sorted(p.name for p in (REPO / "notebooks").glob("*.ipynb")))
def test_notebook_runs_top_to_bottom_on_a_test_run(name, trained_run):
    import nbformat
    from nbclient import NotebookClient

    _, run, _ = trained_run
    path = REPO / "notebooks" / name
    nb = nbformat.read(path, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), f"{name} carries stored outputs"
    os.environ["MINKLOCPP_RUN"] = str(run)
    try:
        NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(REPO / "notebooks")}}
        ).execute()
    finally:
        os.environ.pop("MINKLOCPP_RUN", None)
    images = sum(1 for c in nb.cells if c.cell_type == "code" for o in c.outputs if "image/png" in o.get("data", {}))
    assert images >= 1
