"""The MinkLoc3Dv2 recipe as published (as far as this machine goes) on hand-made runs: what counts as the published
recipe, rows labelled with their recipe, Oxford's numbers only beside a row that follows it, and the claims."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from minklocpp.reporting.claims import (
    FAILS,
    HOLDS,
    OXFORD_V2,
    PP_V2_VS_PP,
    PP_V2_VS_V2,
    UNRESOLVED,
    V2_PUBLISHED,
    check_claims,
)
from minklocpp.reporting.report import table_recipes, table_recipes_v2
from minklocpp.reporting.rows import matches_published_v2, recipe_label, row_of
from minklocpp.reporting.runs import Run
from test_claims import JITTER, _head

TRIPLET = "minklocpp.losses.triplet.MultiHeadBatchHardTripletLoss"
SMOOTHAP = "minklocpp.losses.smoothap.MultiHeadTruncatedSmoothAP"
SEEDS = (1, 2, 3)
PUBLISHED = {"batch": 128, "split": 32, "per_place": 6, "lr": 1e-3, "unit": True}


def _run(
    name: str, seed: int, modality: str, rate: float, v2: bool, table: str = "recipes_v2_converged", **recipe
) -> Run:
    """The v2 model (Smooth-AP, the v2 backbone) with ``recipe`` (batch, split, per_place, lr, unit), or MinkLoc3D /
    MinkLoc++ on their own recipe (batches growing from 16, pairs, LR 3e-3, raw descriptors)."""
    r = {"batch": 16, "split": None, "per_place": 2, "lr": 3e-3, "unit": False, **recipe}
    cfg = OmegaConf.create(
        {
            "seed": seed,
            "ablation": {"table": table},
            "modality": {"name": modality},
            "loss": {"_target_": SMOOTHAP if v2 else TRIPLET, "alpha": 0.5, "beta": 0.0},
            "model": {
                "cloud": {"backbone": {"planes": [64, 128, 64, 32] if v2 else [32, 64, 64]}, "normalize": False},
                "image": {"normalize": False},
                "normalize_descriptors": r["unit"],
            },
            "data": {"name": "synthetic", "loader": {"batch_size": r["batch"], "positives_per_place": r["per_place"]}},
            "callbacks": {"batch_size": None if v2 else {"limit": 160}},
            "module": {"batch_split_size": r["split"], "lr_overrides": {"image": 1e-3}},
            "optimizer": {"lr": r["lr"]},
            "trainer": {"max_epochs": 120 if v2 else 60},
        }
    )
    head = "cloud" if modality == "cloud" else "fused"
    return Run(Path(f"runs/{name}_s{seed}"), cfg, {"dataset": "synthetic", "primary": head, head: _head(rate, seed)})


def test_the_published_recipe_is_every_piece_of_it():
    assert matches_published_v2(_run("v2", 1, "cloud", 0.5, True, **PUBLISHED))
    assert matches_published_v2(_run("pp", 1, "multimodal", 0.5, True, **PUBLISHED))  # image LR 1e-3 as well
    for change in ({"batch": 64}, {"split": None}, {"per_place": 2}, {"lr": 3e-3}, {"unit": False}):
        assert not matches_published_v2(_run("v2", 1, "cloud", 0.5, True, **{**PUBLISHED, **change})), change
    assert not matches_published_v2(_run("v1", 1, "cloud", 0.5, False, **PUBLISHED))  # MinkLoc3D's loss and backbone


def test_rows_are_labelled_with_batch_positives_lr_and_normalisation():
    v2 = _run("v2", 1, "cloud", 0.5, True, **PUBLISHED)
    assert recipe_label(v2) == "batch 128 in chunks of 32, 6 per place, LR 0.001, unit descriptors"
    assert (
        row_of("recipes_v2_converged", v2)
        == "MinkLoc3Dv2 (batch 128 in chunks of 32, 6 per place, LR 0.001, unit descriptors)"
    )
    pp = _run("pp", 1, "multimodal", 0.5, False)
    assert (
        row_of("recipes_v2_converged", pp)
        == "MinkLoc++ (batch 16 growing to 160, pairs, LR 0.003 (image 0.001), raw descriptors)"
    )


def _table() -> list[Run]:
    return (
        [_run("3d", s, "cloud", 0.6, False) for s in SEEDS]
        + [_run("v2", s, "cloud", 0.8 + JITTER[s], True, **PUBLISHED) for s in SEEDS]
        + [_run("pp", s, "multimodal", 0.9, False) for s in SEEDS]
        + [_run("ppv2", s, "multimodal", 0.8, True, **PUBLISHED) for s in SEEDS]
    )


def test_oxfords_numbers_stand_only_beside_a_row_of_the_published_recipe():
    text = table_recipes_v2(_table())
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    v2 = next(v for k, v in rows.items() if k.startswith("MinkLoc3Dv2 ("))
    assert "| 96.3, MinkLoc3D 93.0 (published: batch 2048, raw descriptors, 400 epochs) |" in v2
    assert "− MinkLoc3D: +20.6 [" in v2 and "better" in v2
    three_d = next(v for k, v in rows.items() if k.startswith("MinkLoc3D ("))
    assert three_d.endswith("| — | — | 3 |")  # no comparison, no Oxford number
    ppv2 = next(v for k, v in rows.items() if k.startswith("MinkLoc++, v2 recipe ("))
    assert "− MinkLoc++: -10.0 [" in ppv2 and "− MinkLoc3Dv2: -0.6 [" in ppv2
    # the same v2 model at batch 32 and LR 3e-3 is not the published recipe: no Oxford number beside it
    short = [_run("v2b", s, "cloud", 0.8, True, batch=32, unit=True) for s in SEEDS]
    assert "96.3" not in table_recipes_v2(short + _table()[:3]).split("MinkLoc3Dv2 (batch 32", 1)[1].split("\n")[0]


def test_the_published_recipe_claims():
    claims = {c.text: c for c in check_claims({"recipes_v2_converged": _table()}, [])}
    assert claims[V2_PUBLISHED].verdict == HOLDS and claims[V2_PUBLISHED].paper == OXFORD_V2
    assert claims[PP_V2_VS_V2].verdict == UNRESOLVED  # 80 vs 80 +- a query
    assert claims[PP_V2_VS_PP].verdict == FAILS
    assert claims[V2_PUBLISHED].family == "MinkLoc3Dv2 recipe as published, 60–120 epochs (3 claims)"


def test_the_recipe_tables_of_another_recipe_name_it_instead_of_oxfords_numbers():
    runs = [_run("3d", s, "cloud", 0.6, False, table="recipes") for s in SEEDS] + [
        _run("v2", s, "cloud", 0.3, True, table="recipes", batch=32, unit=True) for s in SEEDS
    ]
    claim = next(c for c in check_claims({"recipes": runs}, []) if c.text == "MinkLoc3Dv2 beats MinkLoc3D")
    assert claim.paper == (
        "— (the MinkLoc3Dv2 paper's Oxford 96.3 vs 93.0 is for its published recipe; this arm: batch 32, "
        "pairs, LR 0.003, unit descriptors)"
    )
    published = [_run("v2", s, "cloud", 0.3, True, table="recipes", **PUBLISHED) for s in SEEDS]
    assert next(c for c in check_claims({"recipes": runs[:3] + published}, [])).paper == OXFORD_V2
    text = table_recipes(runs)
    assert "| MinkLoc3Dv2 | batch 32, pairs, LR 0.003, unit descriptors |" in text
    assert "| MinkLoc3D | batch 16 growing to 160, pairs, LR 0.003, raw descriptors |" in text
