"""The plans written before their runs (docs/results/{dropout,recipes_v2,procedure}_converged, procedure_sweep): each
arm's overrides compose a config whose row is the arm's row, an arm ``from`` another plan names an arm there with the
same overrides and seeds (so the plan runner can record its seeds here: checked on a copy), and the claims are the
texts the claims table forms. The published-v2 arm trains on the tiny dataset (slow)."""

from __future__ import annotations

import json
import shlex
import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from minklocpp.reporting import claims as C
from minklocpp.reporting.plans import load_plan, record_done
from minklocpp.reporting.procedure import GRID, grid
from minklocpp.reporting.rows import matches_published_v2, row_of
from minklocpp.reporting.runs import Run

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"
NEW = ("dropout_converged", "recipes_v2_converged", "procedure_sweep", "procedure_converged")
CLAIMS = {
    "dropout_converged": [C.DROPOUT_HELPS, C.DROPOUT_VS_MULTI_HEAD, C.BOTH_VS_MULTI_HEAD],
    "recipes_v2_converged": [C.V2_PUBLISHED, C.PP_V2_VS_V2, C.PP_V2_VS_PP],
    "procedure_sweep": [],
    "procedure_converged": [C.PROCEDURE_HELPS, C.PROCEDURE_VS_PAPER],
}


def _composed(overrides: str) -> Run:
    with initialize_config_dir(version_base="1.3", config_dir=str(ROOT / "conf")):
        cfg = compose("train", overrides=shlex.split(overrides))
    return Run(Path("composed"), cfg, {})


@pytest.mark.parametrize("table", NEW)
def test_every_arm_composes_to_its_row_and_the_claims_are_the_tables(table):
    plan = load_plan(RESULTS / table / "plan.yaml")
    assert plan.table == table and [t for t in plan.margins] == CLAIMS[table]
    for arm in plan.arms:
        run = _composed(arm.overrides)
        assert row_of(table, run) == arm.row, arm.overrides
        assert f"+ablation.table={arm.source[0] if arm.source else table}" in arm.overrides
        if plan.preset.startswith("converged") and arm.source is None and "max_epochs" not in arm.overrides:
            assert run.config.trainer.max_epochs == 60
        if arm.source is not None:
            source = load_plan(RESULTS / arm.source[0] / "plan.yaml")
            there = source.arm(arm.source[1])
            assert there is not None and there.overrides == arm.overrides and there.seeds == arm.seeds


def test_the_published_v2_arms_follow_the_published_recipe_and_the_others_do_not():
    plan = load_plan(RESULTS / "recipes_v2_converged" / "plan.yaml")
    follows = {a.row: matches_published_v2(_composed(a.overrides)) for a in plan.arms}
    assert sorted(follows.values()) == [False, False, True, True]
    assert all(row.startswith(("MinkLoc3Dv2 (", "MinkLoc++, v2 recipe (")) for row, v in follows.items() if v)


def test_the_tuning_plan_holds_both_grids():
    plan = load_plan(RESULTS / "procedure_sweep" / "plan.yaml")
    rows = {a.row for a in plan.arms}
    assert (
        rows == {f"α = {a:g}, β = {b:g}" for a, b in grid("image") + grid("cloud")} and len(rows) == 2 * len(GRID) - 1
    )
    assert plan.dataset == "synthetic_val3" and plan.epochs == 12 and all(a.descriptive for a in plan.arms)


def test_the_plan_runner_can_record_every_shared_seed(tmp_path):
    """What src/plan.py does when it archives a run of an arm others take ``from``: record its seed in every plan."""
    copy = tmp_path / "results"
    for table in NEW + ("modality_converged", "loss_weights_converged"):
        shutil.copytree(RESULTS / table, copy / table, ignore=shutil.ignore_patterns("*_s[0-9]*", "[0-9]*"))
    for table in NEW:
        plan = load_plan(copy / table / "plan.yaml")
        for arm in plan.arms:
            if arm.source is None:
                continue
            source = load_plan(copy / arm.source[0] / "plan.yaml")
            for seed in source.arm(arm.source[1]).seeds:
                record_done(copy / table / "plan.yaml", arm.row, seed)
        assert all(set(a.done) == set(a.seeds) for a in load_plan(copy / table / "plan.yaml").arms if a.source)


@pytest.mark.slow
def test_the_published_v2_arm_trains_on_the_tiny_dataset(tiny_pnv, tmp_path):
    """One epoch of the published-v2 arm's overrides (batches in chunks, groups of 6 of a place, LR 1e-3, unit
    descriptors) on the tiny dataset, with the batch cut to the tiny training set."""
    from tinyrun import run_script, tiny_overrides

    plan = load_plan(RESULTS / "recipes_v2_converged" / "plan.yaml")
    arm = next(a for a in plan.arms if a.row.startswith("MinkLoc3Dv2 ("))
    run = tmp_path / "run"
    overrides = [
        o for o in shlex.split(arm.overrides) if not o.startswith(("+ablation", "trainer.max_epochs", "scheduler"))
    ]
    proc = run_script(
        "train.py",
        tiny_overrides(tiny_pnv, tmp_path, run)
        + overrides
        + [
            "trainer.max_epochs=1",
            "scheduler.milestones=[5]",
            "data.loader.batch_size=24",
            "module.batch_split_size=8",
            "+trainer.limit_train_batches=2",
            "test=false",
        ],
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    cfg = (run / ".hydra" / "config.yaml").read_text()
    assert "positives_per_place: 6" in cfg and "normalize_descriptors: true" in cfg
    hist = json.loads((run / "history.json").read_text())["epochs"]
    assert hist[0]["lr"] == pytest.approx(1e-3) and hist[0]["batch_size"] == 24
