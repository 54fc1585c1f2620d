"""The recipe table (MinkLoc3D / MinkLoc3Dv2 / MinkLoc++ / MinkLoc++ on the v2 recipe) on hand-made runs: rows
told apart by the loss, paired comparisons with known answers, the v1 rows borrowed from the modality table only
when the setups match up to the recipe's pieces."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from minklocpp.reporting.report import report, shared_rows, table_recipes, uses_v2_recipe
from minklocpp.reporting.runs import Run
from test_claims import JITTER, _baseline, _head

TRIPLET = "minklocpp.losses.triplet.MultiHeadBatchHardTripletLoss"
SMOOTHAP = "minklocpp.losses.smoothap.MultiHeadTruncatedSmoothAP"


def _run(
    name: str,
    seed: int,
    modality: str,
    rate: float,
    v2: bool,
    table: str = "recipes",
    epochs: int | None = 12,
    v2_backbone: bool | None = None,
) -> Run:
    """A hand-made run: the v2 training (Smooth-AP, batches of 128 in chunks) when ``v2``, the v2 backbone when
    ``v2_backbone`` (default: ``v2``)."""
    head = "cloud" if modality == "cloud" else "fused"
    wide = v2 if v2_backbone is None else v2_backbone
    cfg = OmegaConf.create(
        {
            "seed": seed,
            "ablation": {"table": table},
            "modality": {"name": modality},
            "loss": {
                "_target_": SMOOTHAP if v2 else TRIPLET,
                "alpha": 0.5,
                "beta": 0.0,
                **({"tau": 0.01} if v2 else {"margin": 0.2}),
            },
            "model": {"cloud": {"backbone": {"planes": [64, 128, 64, 32] if wide else [32, 64, 64]}}},
            "data": {"loader": {"batch_size": 128 if v2 else 16, "max_points": 1024}},
            "module": {"batch_split_size": 32 if v2 else None},
            "trainer": {"max_epochs": epochs},
        }
    )
    results = {"dataset": "synthetic", "primary": head, head: _head(rate, seed)}
    return Run(Path(f"runs/{name}_s{seed}"), cfg, results)


SEEDS = (1, 2, 3)


def test_rows_are_told_apart_by_the_loss_and_paired_with_what_they_change():
    runs = (
        [_run("3d", s, "cloud", 0.5, False) for s in SEEDS]
        + [_run("3dv2", s, "cloud", 0.5, True) for s in SEEDS]
        + [_run("pp", s, "multimodal", 0.9, False) for s in SEEDS]
        + [_run("ppv2", s, "multimodal", 0.2, True) for s in SEEDS]
    )
    assert [uses_v2_recipe(r) for r in runs[2:4]] == [False, True]
    text = table_recipes(runs, [_baseline("cloud", 0.3), _baseline("fused", 0.4)])
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "| 50.0 ± 0.0 [50.0, 50.0] |" in rows["MinkLoc3Dv2"] and "− MinkLoc3D: +0.0" in rows["MinkLoc3Dv2"]
    assert "not resolved" in rows["MinkLoc3Dv2"]  # the same hit rate: no difference
    assert "− MinkLoc3D: +40.0" in rows["MinkLoc++"] and "better" in rows["MinkLoc++"]
    # on the v2 recipe the fusion loses to LiDAR only and to MinkLoc++
    v2 = rows["MinkLoc++, v2 recipe"]
    assert "− MinkLoc++: -70.0" in v2 and "− MinkLoc3Dv2: -30.0" in v2 and v2.count("worse") == 2
    assert "training-free cloud (base_cloud)" in rows and "training-free fused (base_fused)" in rows


def test_v1_rows_are_borrowed_from_the_modality_table_only_at_the_same_budget():
    rec = [_run("3dv2", s, "cloud", 0.5, True) for s in SEEDS]
    same = [_run("3d", s, "cloud", 0.4, False, table="modality") for s in SEEDS]
    longer = [_run("3d60", s, "cloud", 0.4, False, table="modality", epochs=60) for s in SEEDS]
    got = shared_rows({"recipes": rec, "modality": same + longer})["recipes"]
    assert sorted(r.path.name for r in got) == sorted([r.path.name for r in rec + same])
    assert "### The MinkLoc3Dv2 recipe and MinkLoc++ — synthetic, 6 runs" in report(rec + same)


def test_recipe_claims_ask_whether_the_fusion_still_helps_on_the_v2_recipe():
    from minklocpp.reporting.claims import FAILS, HOLDS, UNRESOLVED, check_claims

    runs = (
        [_run("3d", s, "cloud", 0.5, False) for s in SEEDS]
        + [_run("3dv2", s, "cloud", 0.52 + JITTER[s], True) for s in SEEDS]
        + [_run("pp", s, "multimodal", 0.9, False) for s in SEEDS]
        + [_run("ppv2", s, "multimodal", 0.8, True) for s in SEEDS]
    )
    claims = {c.text: c.verdict for c in check_claims({"recipes": runs}, [])}
    assert claims == {
        "MinkLoc3Dv2 beats MinkLoc3D": UNRESOLVED,  # 30-33 vs 30 hits of 60 per pair, per seed
        "MinkLoc++, v2 recipe beats MinkLoc3Dv2": HOLDS,
        "MinkLoc++, v2 recipe beats MinkLoc++": FAILS,
    }


def test_the_halves_of_the_v2_recipe_are_rows_of_their_own_paired_with_minkloc3d():
    """The v2 backbone with MinkLoc3D's training and the v2 training with MinkLoc3D's backbone are told apart from
    MinkLoc3D and MinkLoc3Dv2, each compared with MinkLoc3D; the MinkLoc3D row is still borrowed when only they
    and the v2 models were run."""
    rec = (
        [_run("3dv2", s, "cloud", 0.5, True) for s in SEEDS]
        + [_run("bb", s, "cloud", 0.6, False, v2_backbone=True) for s in SEEDS]
        + [_run("tr", s, "cloud", 0.3, True, v2_backbone=False) for s in SEEDS]
    )
    v1 = [_run("3d", s, "cloud", 0.4, False, table="modality") for s in SEEDS]
    got = shared_rows({"recipes": rec, "modality": v1})["recipes"]
    assert sorted(r.path.name for r in got) == sorted(r.path.name for r in rec + v1)
    text = table_recipes(got)
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    backbone = rows["MinkLoc3D + the v2 backbone"]
    assert "− MinkLoc3D: +20.0" in backbone and "better" in backbone
    assert (
        "− MinkLoc3D: -10.0" in rows["MinkLoc3D + the v2 training"] and "worse" in rows["MinkLoc3D + the v2 training"]
    )
    assert "− MinkLoc3D: +10.0" in rows["MinkLoc3Dv2"]
    assert [r.split(" | ")[0].lstrip("| ") for r in text.splitlines() if r.startswith("| ") and "runs" not in r] == [
        "MinkLoc3D",
        "MinkLoc3D + the v2 backbone",
        "MinkLoc3D + the v2 training",
        "MinkLoc3Dv2",
    ]


def test_the_converged_table_keeps_its_rows_and_claims_apart_from_the_standard_budget():
    """Runs of ablation.table=recipes_converged make a table and claims of their own; none of them joins the
    12-epoch table's rows, and no 12-epoch run is borrowed into it."""
    from minklocpp.reporting.claims import FAILS, check_claims

    short = [_run("3dv2", s, "cloud", 0.5, True) for s in SEEDS] + [
        _run("3d", s, "cloud", 0.4, False, table="modality") for s in SEEDS
    ]
    long_ = [_run("c3dv2", s, "cloud", 0.3, True, table="recipes_converged", epochs=60) for s in SEEDS] + [
        _run("c3d", s, "cloud", 0.6, False, table="recipes_converged", epochs=60) for s in SEEDS
    ]
    text = report(short + long_)
    assert "### The MinkLoc3Dv2 recipe and MinkLoc++ — synthetic, 6 runs" in text
    assert "### The MinkLoc3Dv2 recipe and MinkLoc++, 60 epochs — synthetic, 6 runs" in text
    converged = text.split("60 epochs — synthetic", 1)[1]
    assert "− MinkLoc3D: -30.0" in converged
    tables = {"recipes": short[:3], "modality": short[3:], "recipes_converged": long_}
    claims = {(c.text, c.budget): c.verdict for c in check_claims(tables, [])}
    assert claims[("MinkLoc3Dv2 beats MinkLoc3D", "60 epochs")] == FAILS
    assert ("MinkLoc3Dv2 beats MinkLoc3D", "12 epochs") in claims


def test_the_converged_table_is_labelled_with_the_epochs_its_runs_recorded():
    """The longer table's title and claims' budget name the runs' trainer.max_epochs (without a plan), not a fixed
    budget."""
    from minklocpp.reporting.claims import check_claims

    long_ = [_run("c3dv2", s, "cloud", 0.3, True, table="recipes_converged", epochs=90) for s in SEEDS] + [
        _run("c3d", s, "cloud", 0.6, False, table="recipes_converged", epochs=90) for s in SEEDS
    ]
    assert "### The MinkLoc3Dv2 recipe and MinkLoc++, 90 epochs — synthetic, 6 runs" in report(long_)
    assert ("MinkLoc3Dv2 beats MinkLoc3D", "90 epochs") in {
        (c.text, c.budget) for c in check_claims({"recipes_converged": long_}, [])
    }
    mixed = long_[:3] + [_run("c3d", s, "cloud", 0.6, False, table="recipes_converged", epochs=60) for s in SEEDS]
    assert "### The MinkLoc3Dv2 recipe and MinkLoc++, 60–90 epochs — synthetic, 6 runs" in report(mixed)
    assert check_claims({"recipes_converged": []}, []) == []
    unrecorded = [_run("c3d", s, "cloud", 0.6, False, table="recipes_converged", epochs=None) for s in SEEDS]
    assert "### The MinkLoc3Dv2 recipe and MinkLoc++, epochs not recorded — synthetic, 3 runs" in report(unrecorded)
