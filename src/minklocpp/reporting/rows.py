"""The rows of the ablation tables: which row of a table a run is in, told from its own config.

A run's row is read from its config (modality, pooling, fusion, loss weights, recipe), so no file names or labels
need to agree; `row_of` names it the way the tables and claims print it, and a table's plan
(`minklocpp.reporting.plans`) names its arms by these labels.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable

from minklocpp.reporting.runs import Run

MODALITY_LABEL = {"image": "RGB", "cloud": "3D", "multimodal": "RGB + 3D"}
POOLING_LABEL = {"SPoC": "SPoC", "MAC": "MAC", "GeM": "GeM", "NetVLAD": "NetVLAD", "NetVLAD-CG": "NetVLAD-CG"}


def _pooling(run: Run) -> str:
    branch = "cloud" if run.config.modality.name == "cloud" else "image"
    pool = run.config.model[branch].pooling
    name = pool._target_.rsplit(".", 1)[-1]
    if name == "NetVLAD" and pool.get("gating"):
        name = "NetVLAD-CG"
    return POOLING_LABEL.get(name, name)


def _fusion(run: Run) -> tuple[str, str]:
    f = run.config.model.fusion
    kind = "Concatenation" if f._target_.endswith("ConcatFusion") else "Addition"
    head = f.get("head")
    return kind, ("-" if head is None else {"FCHead": "FC", "MLPHead": "MLP"}.get(head._target_.rsplit(".", 1)[-1], head._target_))


def by_loss_weights(runs: list[Run]) -> dict[tuple[float, float], list[Run]]:
    """(alpha, beta) -> the runs (seeds) trained with those loss weights."""
    groups: dict[tuple[float, float], list[Run]] = defaultdict(list)
    for r in runs:
        groups[(float(r.config.loss.alpha), float(r.config.loss.beta))].append(r)
    return groups


# (modality, v2 training, v2 backbone, label, the rows it is compared with): the two recipes' models, and the two
# halves of the v2 recipe on their own (its backbone with MinkLoc3D's training; its training with MinkLoc3D's backbone)
RECIPE_ROWS = (
    ("cloud", False, False, "MinkLoc3D", ()),
    ("cloud", False, True, "MinkLoc3D + the v2 backbone", (("cloud", False, False),)),
    ("cloud", True, False, "MinkLoc3D + the v2 training", (("cloud", False, False),)),
    ("cloud", True, True, "MinkLoc3Dv2", (("cloud", False, False),)),
    ("multimodal", False, False, "MinkLoc++", (("cloud", False, False),)),
    ("multimodal", True, True, "MinkLoc++, v2 recipe", (("multimodal", False, False), ("cloud", True, True))),
)
CONVERGED = "_converged"  # the suffix of a table that repeats another at the converged budget (preset=converged)
# MinkLoc3Dv2's cloud backbone (conf/cloud_backbone/minkloc3dv2.yaml), told by its planes
V2_BACKBONE_PLANES = [64, 128, 64, 32]


def uses_v2_recipe(run: Run) -> bool:
    """Trained the MinkLoc3Dv2 way, told by its defining piece: the truncated Smooth-AP loss."""
    return "SmoothAP" in str((run.config.get("loss") or {}).get("_target_", ""))


def uses_v2_backbone(run: Run) -> bool:
    """The cloud branch is MinkLoc3Dv2's wider FPN (planes 64-128-64-32)."""
    backbone = ((run.config.get("model") or {}).get("cloud") or {}).get("backbone") or {}
    return list(backbone.get("planes") or []) == V2_BACKBONE_PLANES


def by_recipe(runs: list[Run]) -> dict[tuple[str, bool, bool], list[Run]]:
    """(modality name, trained the v2 way, v2 backbone) -> runs."""
    groups: dict[tuple[str, bool, bool], list[Run]] = defaultdict(list)
    for r in runs:
        groups[(r.config.modality.name, uses_v2_recipe(r), uses_v2_backbone(r))].append(r)
    return groups


def _recipe_row(run: Run) -> str:
    key = (run.config.modality.name, uses_v2_recipe(run), uses_v2_backbone(run))
    return next((label for m, t, b, label, _ in RECIPE_ROWS if (m, t, b) == key), f"{key}")


def _aggregation_row(run: Run) -> str:
    kind, head = _fusion(run)
    return kind if head == "-" else f"{kind} + {head}"


# table -> the row a run is in, as the tables and claims label it (a plan's arms name these rows: reporting.plans)
ROW_OF: dict[str, Callable[[Run], str]] = {
    "modality": lambda r: MODALITY_LABEL.get(r.config.modality.name, r.config.modality.name),
    "loss_weights": lambda r: f"α = {float(r.config.loss.alpha):g}, β = {float(r.config.loss.beta):g}",
    "pooling": lambda r: f"{MODALITY_LABEL.get(r.config.modality.name, r.config.modality.name)} {_pooling(r)}",
    "aggregation": _aggregation_row,
    "recipes": _recipe_row,
}


def row_of(table: str, run: Run) -> str:
    """The row label of ``run`` in ``table`` (a ``*_converged`` table labels its rows as the table it repeats)."""
    base = table.removesuffix(CONVERGED)
    if base not in ROW_OF:
        raise ValueError(f"table '{table}' has no rows a plan can name (known: {sorted(ROW_OF)})")
    return ROW_OF[base](run)
