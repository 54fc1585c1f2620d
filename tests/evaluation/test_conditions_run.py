"""The conditions protocol end to end on the tiny dataset: eval.py of a trained tiny run and baseline.py with
``eval/protocol=conditions``, on real-data configs (runs mapped to conditions, headings from the trajectory), the
authors' pickles included; the Tab. VII table drawn from those run directories, through report.py."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from data_layout import oxford_pickles_overrides, plant_authors_layout  # the authors' pickles, by hand
from tinyrun import run_hydra_main, run_main, run_script, tiny_overrides

pytestmark = pytest.mark.slow


def conditions_overrides(runs: list[str]) -> list[str]:
    """Run 0 is the database; run 1 was driven at night, run 2 in rain (as a user maps Oxford runs by their dates)."""
    return [
        "eval/protocol=conditions",
        "eval/protocol/labels=runs",
        "eval/protocol/poses=trajectory",
        f"eval.protocol.labels.runs={{{runs[1]}: night, {runs[2]}: rain}}",
        f"eval.protocol.labels.reference={runs[0]}",
    ]


def _checkpoint(run: Path) -> Path:
    return run / json.loads((run / "results.json").read_text())["checkpoint"]


def _check_result(doc: dict, runs: list[str], heads: set[str]) -> dict:
    res = doc["conditions"]
    assert res["reference"] == runs[0] and res["poses"].startswith("positions of the evaluation set")
    assert list(res["conditions"]) == ["night", "rain"]
    assert res["conditions"]["night"]["group"] == "night" and res["conditions"]["rain"]["group"] == "day"
    assert res["conditions"]["night"]["runs"] == [runs[1]] and res["conditions"]["rain"]["runs"] == [runs[2]]
    assert set(res["heads"]) == heads
    for cond, info in res["conditions"].items():
        assert info["num_queries"] > 0 and info["oracle"] == 100.0  # the tiny runs visit the same places
        for head in heads:
            r = res["heads"][head][cond]
            assert len(r["hits"]) == info["num_queries"]
            assert r["success"] == pytest.approx(100.0 * r["hits"].count("1") / info["num_queries"])
            assert r["success"] <= r["recall_at_1"]  # within 5 m of the same positions is within 25 m
    return res


@pytest.fixture(scope="module")
def conditions_runs(trained_run, tiny_pnv, tmp_path_factory) -> dict:
    tmp, run, _ = trained_run
    out = tmp_path_factory.mktemp("conditions")
    runs = tiny_pnv["runs"]
    ev = out / "eval"
    proc = run_script(
        "eval.py", tiny_overrides(tiny_pnv, tmp, ev) + [f"ckpt_path={_checkpoint(run)}"] + conditions_overrides(runs)
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    base = out / "baseline"
    proc_b = run_script(
        "baseline.py",
        tiny_overrides(tiny_pnv, tmp, base, data_only=True)
        + ["baseline=bev_grid", "tune=false", "baseline.descriptor.cells=4", f"hydra.run.dir={base}"]
        + conditions_overrides(runs),
    )
    assert proc_b.returncode == 0, proc_b.stderr[-3000:]
    return {"eval": (ev, proc), "baseline": (base, proc_b), "train": run, "runs": runs, "tmp": out}


def test_eval_scores_each_condition_against_the_reference(conditions_runs):
    ev, proc = conditions_runs["eval"]
    doc = json.loads((ev / "results.json").read_text())
    res = _check_result(doc, conditions_runs["runs"], {"fused", "cloud", "image"})
    assert res["model"]["seed"] is not None and res["model"]["trained_on"] == "oxford"
    assert "conditions protocol: database" in proc.stdout and "night" in proc.stdout
    assert doc["fused"]["ar1"] is not None  # the standard protocol's results stay


def test_baseline_scores_each_condition_with_its_own_ranking(conditions_runs):
    base, _ = conditions_runs["baseline"]
    doc = json.loads((base / "results.json").read_text())
    res = _check_result(doc, conditions_runs["runs"], {"cloud"})
    assert res["model"]["seed"] is None


def test_authors_pickles_query_one_condition_against_another(conditions_runs, tmp_path):
    """data=oxford_pickles: the authors' evaluation pickles as published (protocol 2), runs mapped to conditions."""
    info = plant_authors_layout(tmp_path / "authors")
    out = tmp_path / "eval"
    common = [
        "data.loader.quantization_step=0.05",
        "data.loader.eval_batch_size=8",
        "trainer.enable_progress_bar=false",
        "threads=1",
        f"hydra.run.dir={out}",
    ]
    proc = run_script(
        "eval.py",
        oxford_pickles_overrides(info, tmp_path)
        + common
        + [f"ckpt_path={_checkpoint(conditions_runs['train'])}"]
        + conditions_overrides(info["runs"]),
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = _check_result(json.loads((out / "results.json").read_text()), info["runs"], {"fused", "cloud", "image"})
    assert res["database"] == 12 and res["conditions"]["night"]["num_queries"] == 12  # the authors' sets: every submap
    bad = run_hydra_main(  # in-process: a refusal at start (the eval.py above is the command line)
        "eval.py",
        oxford_pickles_overrides(info, tmp_path)
        + common[:-1]
        + [f"hydra.run.dir={tmp_path / 'bad'}"]
        + [f"ckpt_path={_checkpoint(conditions_runs['train'])}"]
        + conditions_overrides(info["runs"])
        + ["eval.protocol.labels.reference=2013-01-01-00-00-00"],
    )
    assert (
        bad.returncode == 1
        and "eval.protocol.labels.reference: run '2013-01-01-00-00-00' is not in the evaluation set" in bad.stderr
    )
    assert "conditions protocol" not in bad.stdout  # refused before the model ran


def test_the_table_is_drawn_from_the_run_directories(conditions_runs):
    from minklocpp.reporting.conditions import conditions_table
    from minklocpp.reporting.runs import find_runs

    ev, base = conditions_runs["eval"][0], conditions_runs["baseline"][0]
    table = conditions_table(find_runs([ev, base]))
    lines = table.splitlines()
    header = next(line for line in lines if line.startswith("| row"))
    assert header.index("day: rain") < header.index("night: night")
    rgb3d = next(line for line in lines if line.startswith("| RGB + 3D |"))
    fused = json.loads((ev / "results.json").read_text())["conditions"]["heads"]["fused"]
    assert f"{fused['rain']['success']:.1f} ({fused['rain']['recall_at_1']:.1f})" in rgb3d
    assert "| paper: MinkLoc++ | 3D+RGB | — | — | 79.1 | 80.6 |" in table  # rain, night: the paper's numbers
    assert any(line.startswith("| training-free bev_grid | 3D | — | LPD-Net |") for line in lines)
    assert "| paper: LPD-Net | 3D | — | — | — | 77.3 |" in table
    assert "| oracle (nearest in position) | — | — | — | 100.0 | 100.0 |" in table
    # report.py draws it beside the other tables (in-process: tests/reporting/test_gallery.py runs its command line)
    proc = run_main(
        "report.py", [str(ev), str(base), "--baselines", "--out", str(conditions_runs["tmp"] / "report.md")]
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    text = (conditions_runs["tmp"] / "report.md").read_text()
    assert "Localisation per condition (paper Tab. VII)" in text and table in text
