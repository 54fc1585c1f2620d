"""The rows of the ablation tables: which row of a table a run is in, told from its own config.

A run's row is read from its config (modality, pooling, fusion, loss weights, recipe, modality dropout), so no file
names or labels need to agree; `row_of` names it the way the tables and claims print it, and a table's plan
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
    return kind, (
        "-" if head is None else {"FCHead": "FC", "MLPHead": "MLP"}.get(head._target_.rsplit(".", 1)[-1], head._target_)
    )


def loss_weights(run: Run) -> tuple[float, float]:
    """(alpha, beta): the weights of the cloud and the image loss terms."""
    return float(run.config.loss.alpha), float(run.config.loss.get("beta", 0.0))


def loss_weights_label(weights: tuple[float, float]) -> str:
    """'α = 0.5, β = 0': a row of the loss-weight tables."""
    return f"α = {weights[0]:g}, β = {weights[1]:g}"


def by_loss_weights(runs: list[Run]) -> dict[tuple[float, float], list[Run]]:
    """(alpha, beta) -> the runs (seeds) trained with those loss weights."""
    groups: dict[tuple[float, float], list[Run]] = defaultdict(list)
    for r in runs:
        groups[loss_weights(r)].append(r)
    return groups


def modality_dropout(run: Run) -> tuple[float, tuple[str, ...]] | None:
    """(rate, the modalities it may drop) of the run's ``model.modality_dropout``; None without one (a run
    from before the option existed has none)."""
    md = (run.config.get("model") or {}).get("modality_dropout")
    if not md or not float(md.get("rate", 0.0)) > 0:
        return None
    return float(md.rate), tuple(str(m) for m in md.get("modalities", ("cloud", "image")))


def dropout_label(run: Run) -> str:
    """'no dropout' or 'modality dropout 0.667 (cloud or image)'."""
    md = modality_dropout(run)
    return "no dropout" if md is None else f"modality dropout {md[0]:g} ({' or '.join(md[1])})"


def _dropout_row(run: Run) -> str:
    """'modality dropout 0.667 (cloud or image), α = 0, β = 0': the remedy and the loss weights."""
    return f"{dropout_label(run)}, {loss_weights_label(loss_weights(run))}"


def recipe_label(run: Run) -> str:
    """What a recipe row is trained with: 'batch 128 in chunks of 32, 6 per place, LR 1e-3, unit descriptors'.

    The batch (fixed, or growing on active triplets to its limit: ``callbacks.batch_size``), the staged
    backward's chunk (``module.batch_split_size``), the elements of one place per group of the sampler
    (``data.loader.positives_per_place``; 2: pairs), the learning rate (the image branch's when it differs,
    ``module.lr_overrides.image``) and whether the descriptors are L2-normalised."""
    cfg = run.config
    loader = (cfg.get("data") or {}).get("loader") or {}
    grow = (cfg.get("callbacks") or {}).get("batch_size")
    batch = f"batch {loader.get('batch_size')}"
    if grow:
        batch += f" growing to {grow.get('limit')}"
    split = (cfg.get("module") or {}).get("batch_split_size")
    if split:
        batch += f" in chunks of {split}"
    per_place = int(loader.get("positives_per_place", 2) or 2)
    positives = "pairs" if per_place == 2 else f"{per_place} per place"
    lr = (cfg.get("optimizer") or {}).get("lr")
    image_lr = ((cfg.get("module") or {}).get("lr_overrides") or {}).get("image")
    lr_text = f"LR {float(lr):g}" if lr is not None else "LR ?"
    if run.config.modality.name != "cloud" and image_lr is not None and float(image_lr) != float(lr):
        lr_text += f" (image {float(image_lr):g})"
    return f"{batch}, {positives}, {lr_text}, {'unit' if unit_descriptors(run) else 'raw'} descriptors"


def unit_descriptors(run: Run) -> bool:
    """Every descriptor the run trains is L2-normalised (``model.normalize_descriptors``, or each used branch's
    ``normalize``)."""
    model = run.config.get("model") or {}
    if model.get("normalize_descriptors"):
        return True
    branches = {"cloud": ("cloud",), "image": ("image",)}.get(run.config.modality.name, ("cloud", "image"))
    return all(bool((model.get(b) or {}).get("normalize")) for b in branches)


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


# the MinkLoc3Dv2 recipe as published (jac99/MinkLoc3Dv2, config/config_baseline_v2.txt), as far as this suite
# follows it on CPU: the v2 training and backbone, a fixed batch of at least this many elements through the staged
# backward, Adam at lr 1e-3, several positives per anchor in a batch. The published batch is 2048 and its
# descriptors are raw; on this benchmark raw descriptors do not learn (docs/minkloc3dv2.md), so unit ones are used.
PUBLISHED_V2_MIN_BATCH = 128
PUBLISHED_V2_LR = 1e-3


def matches_published_v2(run: Run) -> bool:
    """Trained with the MinkLoc3Dv2 recipe as published, as far as this suite goes (`PUBLISHED_V2_MIN_BATCH`): the
    v2 loss and backbone, a fixed batch of >= 128 through the staged backward, LR 1e-3 for every branch, more than
    2 elements of a place per group, unit descriptors."""
    cfg = run.config
    loader = (cfg.get("data") or {}).get("loader") or {}
    module = cfg.get("module") or {}
    lr = float((cfg.get("optimizer") or {}).get("lr", 0.0))
    image_lr = (module.get("lr_overrides") or {}).get("image")
    return (
        uses_v2_recipe(run)
        and uses_v2_backbone(run)
        and not (cfg.get("callbacks") or {}).get("batch_size")
        and int(loader.get("batch_size", 0)) >= PUBLISHED_V2_MIN_BATCH
        and bool(module.get("batch_split_size"))
        and lr == PUBLISHED_V2_LR
        and (cfg.modality.name == "cloud" or image_lr is None or float(image_lr) == lr)
        and int(loader.get("positives_per_place", 2) or 2) > 2
        and unit_descriptors(run)
    )


def _recipe_v2_row(run: Run) -> str:
    """'MinkLoc3Dv2 (batch 128 in chunks of 32, 6 per place, LR 0.001, unit descriptors)': the model and its recipe."""
    return f"{_recipe_row(run)} ({recipe_label(run)})"


def _aggregation_row(run: Run) -> str:
    kind, head = _fusion(run)
    return kind if head == "-" else f"{kind} + {head}"


# table -> the row a run is in, as the tables and claims label it (a plan's arms name these rows: reporting.plans)
ROW_OF: dict[str, Callable[[Run], str]] = {
    "modality": lambda r: MODALITY_LABEL.get(r.config.modality.name, r.config.modality.name),
    "loss_weights": lambda r: loss_weights_label(loss_weights(r)),
    "pooling": lambda r: f"{MODALITY_LABEL.get(r.config.modality.name, r.config.modality.name)} {_pooling(r)}",
    "aggregation": _aggregation_row,
    "recipes": _recipe_row,
    "recipes_v2": _recipe_v2_row,
    "dropout": _dropout_row,
    # the paper's procedure (Sec. III-B, reporting.procedure): its rows are loss weights (step 2's tuning grid,
    # procedure_sweep; step 3's converged runs, procedure_converged)
    "procedure": lambda r: loss_weights_label(loss_weights(r)),
    "procedure_sweep": lambda r: loss_weights_label(loss_weights(r)),
}


def row_of(table: str, run: Run) -> str:
    """The row label of ``run`` in ``table`` (a ``*_converged`` table labels its rows as the table it repeats)."""
    base = table.removesuffix(CONVERGED)
    if base not in ROW_OF:
        raise ValueError(f"table '{table}' has no rows a plan can name (known: {sorted(ROW_OF)})")
    return ROW_OF[base](run)
