"""Tables in the shape of the paper's, from run directories (``src/report.py``).

A run belongs to a table when its config has ``ablation.table`` (the sweeps in ``sweeps/`` set it);
its row and column are read from the run's own config (modality, pooling, fusion, loss weights), so
no file names or labels need to agree. Cells are mean ± std over the runs that share them (seeds).
Runs without a table are listed in a plain table of AR@1 / AR@1% per descriptor.

A table with a plan (``docs/results/<table>/plan.yaml``, `minklocpp.reporting.plans`) shows its planned runs,
its budget, and the runs beyond the plan in a table of their own (exploratory). Paired comparisons are
`minklocpp.reporting.statistics.paired_t` (seeds x places), each on its own; the claims table corrects for
multiplicity.

Training-free baselines (``src/baseline.py`` runs, found among the given directories) are the floor
of every table: each table of a dataset is followed by the baselines scored on the same test set,
and the modality table has them as rows.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf
from scipy import stats

from minklocpp.heads import BRANCHES, FUSED, HEADS
from minklocpp.reporting.comparisons import ar1_summary, comparison_cell
from minklocpp.reporting.plans import PLATEAU_POINTS, Plan, find_plans, plateau_gain
from minklocpp.reporting.procedure import TRAIN_TABLE, TUNE_TABLE, Choice, check_procedure_plan, procedure_choice
from minklocpp.reporting.rows import (  # noqa: F401  (re-exported: the claims and notebooks read them here)
    CONVERGED,
    MODALITY_LABEL,
    POOLING_LABEL,
    RECIPE_ROWS,
    V2_BACKBONE_PLANES,
    _fusion,
    _pooling,
    by_loss_weights,
    by_recipe,
    dropout_label,
    loss_weights,
    loss_weights_label,
    matches_published_v2,
    modality_dropout,
    recipe_label,
    row_of,
    uses_v2_backbone,
    uses_v2_recipe,
)
from minklocpp.reporting.runs import Run, find_runs
from minklocpp.reporting.statistics import format_p
from minklocpp.reporting.towns import split_towns, towns_section
from minklocpp.run_dir import RunDir

# The paper's chosen configuration of each table: the reference of its paired comparisons.
PAPER_LOSS_WEIGHTS = (0.5, 0.0)
PAPER_POOLING = "GeM"
PAPER_AGGREGATION = ("Concatenation", "-")
PAIRED_NOTE = (
    "differences in AR@1 points with the 95 % t-interval over seeds (seeds × places, docs/statistics.md), "
    "its p-value and in how many seeds the difference has the mean's sign; better / worse when the interval "
    "excludes 0, each comparison on its own (the claims table corrects a table's claims for multiplicity)."
)

DOMINATING_LABEL = {"image": "RGB", "cloud": "PC"}


def mean_std(values: Iterable[float | None]) -> str:
    """'m ± s (n)' over the values that exist; '—' if none."""
    vals = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    if not vals:
        return "—"
    m = float(np.mean(vals))
    if len(vals) == 1:
        return f"{m:.1f}"
    return f"{m:.1f} ± {float(np.std(vals, ddof=1)):.1f}"


def _primary(run: Run) -> dict:
    return run.results[run.results.get("primary", "fused")]


def _md(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def table_loss_weights(runs: list[Run]) -> str:
    """Tab. III: alpha, beta, active triplets (% of mined) per modality on train and val, AR@1 (fused)."""
    groups = by_loss_weights(runs)

    def act(rs: list[Run], split: str, head: str) -> list[float | None]:
        return [
            100 * d["final"][split].get(head) if d and d["final"][split].get(head) is not None else None
            for d in (r.diagnostics for r in rs)
        ]

    def diff(rs: list[Run], split: str) -> list[float | None]:
        out = []
        for d in (r.diagnostics for r in rs):
            s = d["final"][split] if d else {}
            out.append(100 * (s["image"] - s["cloud"]) if "image" in s and "cloud" in s else None)
        return out

    def head_ar1(rs: list[Run], head: str) -> list[float | None]:
        return [r.results[head]["ar1"] if r.results.get(head) else None for r in rs]

    ref = groups.get(PAPER_LOSS_WEIGHTS)
    rows = []
    for (a, b), rs in sorted(groups.items()):
        if (a, b) == PAPER_LOSS_WEIGHTS:
            vs = "reference"
        else:
            vs = comparison_cell(rs, "fused", ref, "fused") if ref else "—"
        rows.append(
            [
                f"{a:g}",
                f"{b:g}",
                mean_std(act(rs, "train", "cloud")),
                mean_std(act(rs, "train", "image")),
                mean_std(diff(rs, "train")),
                mean_std(act(rs, "val", "cloud")),
                mean_std(act(rs, "val", "image")),
                mean_std(diff(rs, "val")),
                str(ar1_summary(rs, "fused")),
                vs,
                mean_std(head_ar1(rs, "cloud")),
                mean_std(head_ar1(rs, "image")),
                verdicts(rs),
                str(len(rs)),
            ]
        )
    header = [
        "α",
        "β",
        "train D_PC",
        "train D_RGB",
        "train RGB−PC",
        "val D_PC",
        "val D_RGB",
        "val RGB−PC",
        "AR@1",
        "vs α = 0.5, β = 0",
        "AR@1 D_PC",
        "AR@1 D_RGB",
        "dominating",
        "runs",
    ]
    note = (
        "Active triplets: % of the mined triplets with non-zero loss at the end of training (last epoch). "
        "AR@1: the fused descriptor, mean ± std [95 % CI]; " + PAIRED_NOTE + " AR@1 D_PC / D_RGB: the unimodal "
        "descriptors of the same models. dominating: the diagnostics' verdict (RGB = image, PC = cloud) and in "
        "how many of the runs."
    )
    return _md(header, rows) + "\n\n" + note + "\n\n" + table_active_counts(runs)


COUNT_HEADS = (("fused", "D_F"), ("cloud", "D_PC"), ("image", "D_RGB"))


def active_counts(run: Run, split: str) -> dict[str, tuple[float, float]]:
    """head -> (active triplets per batch, mined triplets per batch) of the last epoch on ``split`` (train / val):
    the mean over the epoch's batches, as the authors log and the paper's Tab. III counts them. From
    diagnostics.json: the counts (``<split>_active_triplets``) and the fractions (active / mined)."""
    final = (run.diagnostics or {}).get("final") or {}
    counts = final.get(f"{split}_active_triplets") or {}
    epochs = (run.diagnostics or {}).get("epochs") or []
    fractions = (epochs[-1].get(f"{split}_active_fraction") if epochs else None) or {}
    out = {}
    for head, n in counts.items():
        f = fractions.get(head)
        if n is not None and f:
            out[head] = (float(n), float(n) / float(f))
    return out


def _count_cell(runs: list[Run], split: str, head: str) -> str:
    """'11.9 ± 1.2 of 16.2 (73 %)': active per batch, mined per batch, and the active fraction, over the seeds."""
    pairs = [c[head] for c in (active_counts(r, split) for r in runs) if head in c]
    if not pairs:
        return "—"
    active = mean_std(a for a, _ in pairs)
    mined = float(np.mean([m for _, m in pairs]))
    return f"{active} of {mined:.1f} ({100 * float(np.mean([a / m for a, m in pairs])):.0f} %)"


def _count_gap(runs: list[Run], split: str) -> str:
    vals = []
    for c in (active_counts(r, split) for r in runs):
        if "image" in c and "cloud" in c:
            vals.append(c["image"][0] - c["cloud"][0])
    return mean_std(vals)


def table_active_counts(runs: list[Run]) -> str:
    """Tab. III's active triplets as the paper counts them, for every head: active triplets per batch (the mean
    over the last epoch's batches) of the mined ones, with the fraction, on training and validation batches."""
    groups = by_loss_weights(runs)
    rows = []
    for (a, b), rs in sorted(groups.items()):
        cells = [f"{a:g}", f"{b:g}"]
        for split in ("train", "val"):
            cells += [_count_cell(rs, split, h) for h, _ in COUNT_HEADS] + [_count_gap(rs, split)]
        rows.append(cells + [str(len(rs))])
    header = ["α", "β"]
    for split in ("train", "val"):
        header += [f"{split} {n}" for _, n in COUNT_HEADS] + [f"{split} RGB−PC"]
    header.append("runs")
    note = (
        "Active triplets as the paper's Tab. III counts them: the number of mined triplets with non-zero loss per "
        "batch, the mean over the last epoch's batches (the authors' logged epoch mean), mean ± std over seeds, "
        "of the triplets mined per batch (one per anchor: the batch size), and the active fraction; RGB−PC: the "
        "difference of the counts. The paper's batches end at 160 elements (train) and 160 (val), these at the "
        "batch each run reached, so counts compare between rows of one table; fractions compare across tables. "
        "Per epoch: each run's diagnostics.json (`epochs`) and the figure of `src/report.py --figures`."
    )
    return "Active triplets per batch (the paper's counts), every head:\n\n" + _md(header, rows) + "\n\n" + note


def verdicts(runs: list[Run]) -> str:
    """'RGB 2/2', 'none 1/2, RGB 1/2': the dominating modality named by each run's diagnostics."""
    names = [(r.diagnostics or {}).get("final", {}).get("dominating") for r in runs]
    counts: dict[str, int] = defaultdict(int)
    for n in names:
        counts[DOMINATING_LABEL.get(n, n) if n else "none"] += 1
    return ", ".join(f"{k} {v}/{len(runs)}" for k, v in sorted(counts.items()))


def table_modality(runs: list[Run], baselines: list[Run] | None = None) -> str:
    """Tab. IV: RGB, 3D, RGB + 3D: AR@1%, AR@1 of each model's own descriptor; after each learned row,
    the best training-free baseline of that modality (on the same test set)."""
    groups: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        groups[r.config.modality.name].append(r)
    best = best_baselines(baselines or [])
    ref = groups.get("multimodal")
    rows = []
    for m, head in (("image", "image"), ("cloud", "cloud"), ("multimodal", "fused")):
        if m not in groups:
            continue
        vs = (
            "reference"
            if m == "multimodal"
            else f"RGB + 3D − this: {comparison_cell(ref, 'fused', groups[m], head)}"
            if ref
            else "—"
        )
        rows.append(
            [
                MODALITY_LABEL.get(m, m),
                mean_std(_primary(r)["ar1p"] for r in groups[m]),
                str(ar1_summary(groups[m], head)),
                vs,
                str(len(groups[m])),
            ]
        )
        if head in best:
            b = best[head]
            rows.append(
                [
                    f"{MODALITY_LABEL.get(m, m)}, training-free ({baseline_name(b)})",
                    f"{b.results[head]['ar1p']:.1f}",
                    f"{b.results[head]['ar1']:.1f}",
                    f"learned − this: {comparison_cell(groups[m], head, b, head)}",
                    "—",
                ]
            )
    note = "AR@1: mean ± std [95 % CI] over the runs; paired comparisons: " + PAIRED_NOTE
    return _md(["Modality", "AR@1%", "AR@1", "paired comparison", "runs"], rows) + "\n\n" + note


def table_pooling(runs: list[Run]) -> str:
    """Tab. V: AR@1 of the unimodal descriptors per pooling."""
    cells: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in runs:
        cells[(r.config.modality.name, _pooling(r))].append(r)
    cols = [c for c in POOLING_LABEL.values() if any(k[1] == c for k in cells)]
    modalities = [m for m in ("image", "cloud") if any(k[0] == m for k in cells)]
    rows = [[MODALITY_LABEL[m]] + [str(ar1_summary(cells.get((m, c), []), m)) for c in cols] for m in modalities]
    versus = [[MODALITY_LABEL[m]] + [_versus(cells, (m, c), (m, PAPER_POOLING), m) for c in cols] for m in modalities]
    return (
        _md([""] + cols, rows)
        + f"\n\nPaired against {PAPER_POOLING} (the paper's choice), AR@1 points: "
        + PAIRED_NOTE
        + "\n\n"
        + _md([""] + cols, versus)
    )


def table_aggregation(runs: list[Run]) -> str:
    """Tab. VI: AR@1 of the fused descriptor per aggregation (concatenation / addition, then - / FC / MLP)."""
    cells: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in runs:
        cells[_fusion(r)].append(r)
    cols = [c for c in ("-", "FC", "MLP") if any(k[1] == c for k in cells)]
    kinds = [k for k in ("Concatenation", "Addition") if any(x[0] == k for x in cells)]
    rows = [[k] + [str(ar1_summary(cells.get((k, c), []), "fused")) for c in cols] for k in kinds]
    versus = [[k] + [_versus(cells, (k, c), PAPER_AGGREGATION, "fused") for c in cols] for k in kinds]
    return (
        _md([""] + cols, rows)
        + "\n\nPaired against plain concatenation (the paper's choice), AR@1 points: "
        + PAIRED_NOTE
        + "\n\n"
        + _md([""] + cols, versus)
    )


def _versus(cells: dict, key: tuple[str, str], ref_key: tuple[str, str], head: str) -> str:
    """A cell of a paired-comparison table: this cell's runs minus the reference cell's, or why not."""
    if key not in cells:
        return "—"
    if key == ref_key:
        return "reference"
    if ref_key not in cells:
        return "— (no reference runs)"
    return comparison_cell(cells[key], head, cells[ref_key], head)


def trial_points(runs: list[Run]) -> list[tuple[float, float]]:
    """(objective: best validation AR@1, test AR@1) of the fused descriptor, for the trials that have both."""
    return [
        (float(r.results["val_ar1_best"]), float(r.results["fused"]["ar1"]))
        for r in runs
        if r.results.get("val_ar1_best") is not None and (r.results.get("fused") or {}).get("ar1") is not None
    ]


def spearman_permutation(x: list[float], y: list[float], n_resamples: int = 20000) -> tuple[float, float]:
    """(Spearman rho, two-sided permutation p) of paired values: exact over all n! pairings when n! <= n_resamples,
    else a Monte-Carlo permutation test with a fixed seed (p >= 1 / (n_resamples + 1)). scipy's default p for
    Spearman is a t approximation that gives p ~ 1e-24 for a perfect order of 5 trials; the exact p is 2 / 120."""

    def rho(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
        ra, rb = stats.rankdata(a, axis=axis), stats.rankdata(b, axis=axis)
        ra, rb = ra - ra.mean(axis=axis, keepdims=True), rb - rb.mean(axis=axis, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (ra * rb).sum(axis=axis) / np.sqrt((ra**2).sum(axis=axis) * (rb**2).sum(axis=axis))

    xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    observed = float(rho(xa, ya))
    if math.isnan(observed):
        return math.nan, math.nan
    # one sample permuted against the other fixed: n! pairings (two samples would give (n!)^2, all alike)
    res = stats.permutation_test(
        (xa,),
        lambda a, axis=-1: rho(a, np.broadcast_to(ya, a.shape), axis),
        permutation_type="pairings",
        vectorized=True,
        n_resamples=n_resamples,
        alternative="two-sided",
        random_state=0,
    )
    return observed, float(res.pvalue)


def table_optuna(runs: list[Run]) -> str:
    """Trials of an Optuna study over (alpha, beta): best validation AR@1 (the objective) and test AR@1."""
    rows = sorted(
        (
            [
                f"{float(r.config.loss.alpha):.3f}",
                f"{float(r.config.loss.beta):.3f}",
                f"{r.results.get('val_ar1_best') or float('nan'):.1f}",
                f"{r.results['fused']['ar1']:.1f}",
                f"{r.results['fused']['ar1p']:.1f}",
            ]
            for r in runs
        ),
        key=lambda row: -float(row[2]) if row[2] != "nan" else 0.0,
    )
    best = rows[0] if rows else None
    head = f"{len(runs)} trials; best: α = {best[0]}, β = {best[1]} (validation AR@1 {best[2]})" if best else ""
    pairs = trial_points(runs)
    if len(pairs) >= 3:
        rho, p = spearman_permutation([v for v, _ in pairs], [t for _, t in pairs])
        head += (
            f"; rank correlation of the objective with test AR@1: Spearman ρ = {rho:.2f} (permutation {format_p(p)}, "
            f"{len(pairs)} trials)"
            if not math.isnan(rho)
            else "; rank correlation undefined (constant objective or test AR@1)"
        )
    head += "\n\n" if head else ""
    return head + _md(["α", "β", "val AR@1 (objective)", "test AR@1", "test AR@1%"], rows)


def table_recipes(runs: list[Run], baselines: list[Run] | None = None) -> str:
    """MinkLoc3D, its two halves of the v2 recipe, MinkLoc3Dv2, MinkLoc++ and MinkLoc++ on the v2 recipe: AR@1%,
    AR@1 of each model's own descriptor, each paired with the models it changes (RECIPE_ROWS), then the best
    training-free cloud and fused baselines on the same test set."""
    groups = by_recipe(runs)
    labels = {(m, t, b): label for m, t, b, label, _ in RECIPE_ROWS}
    head_of = {"cloud": "cloud", "multimodal": "fused"}
    rows = []
    for modality, training, backbone, label, against in RECIPE_ROWS:
        rs = groups.get((modality, training, backbone))
        if not rs:
            continue
        head = head_of[modality]
        cells = [
            f"− {labels[k]}: {comparison_cell(rs, head, groups[k], head_of[k[0]])}" for k in against if groups.get(k)
        ]
        rows.append(
            [
                label,
                _recipes_of(rs),
                mean_std(_primary(r)["ar1p"] for r in rs),
                str(ar1_summary(rs, head)),
                "; ".join(cells) or "—",
                str(len(rs)),
            ]
        )
    best = best_baselines(baselines or [])
    for head in ("cloud", "fused"):
        if head in best:
            b = best[head]
            rows.append(
                [
                    f"training-free {head} ({baseline_name(b)})",
                    "—",
                    f"{b.results[head]['ar1p']:.1f}",
                    f"{b.results[head]['ar1']:.1f}",
                    "—",
                    "—",
                ]
            )
    note = (
        "AR@1: the model's own descriptor (fused for the multimodal models), mean ± std [95 % CI] over the runs; "
        "paired comparisons: this model minus the named one, "
        + PAIRED_NOTE
        + " The v2 backbone: the wider ECA-FPN; the v2 "
        "training: truncated Smooth-AP on fixed batches (docs/minkloc3dv2.md). recipe: the batch (growing on "
        "active triplets to its limit, or fixed; the staged backward's chunks), the elements of one place per "
        "group of the sampler (pairs: 2), the learning rate and whether the descriptors are L2-normalised (unit) "
        "or raw. None of these rows is the published MinkLoc3Dv2 recipe (batch 2048 at LR 1e-3): Oxford's "
        "numbers are shown beside the rows that follow it (the table of `recipes_v2_converged`)."
    )
    return _md(["model", "recipe", "AR@1%", "AR@1", "paired comparison", "runs"], rows) + "\n\n" + note


def _recipes_of(runs: list[Run]) -> str:
    """The recipe of a row's runs (`recipe_label`), or each of them when they differ."""
    return "; ".join(sorted({recipe_label(r) for r in runs}))


# the MinkLoc3Dv2 paper's Oxford AR@1 (Komorowski, ICPR 2022, Tab. 2, baseline evaluation) for its published recipe
OXFORD_PUBLISHED = {"MinkLoc3Dv2": "96.3", "MinkLoc3D": "93.0"}  # MinkLoc3D: its own paper's recipe


def table_recipes_v2(runs: list[Run], baselines: list[Run] | None = None) -> str:
    """The MinkLoc3Dv2 recipe as published, as far as this machine goes, against MinkLoc3D and MinkLoc++: one row per
    model and recipe (`rows._recipe_v2_row`), each paired with the rows it changes, and the MinkLoc3Dv2 paper's Oxford
    AR@1 only beside a row whose recipe follows the published one (`rows.matches_published_v2`)."""
    by_row: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        by_row[row_of("recipes_v2", r)].append(r)
    head_of = {"cloud": "cloud", "multimodal": "fused"}

    def kind(rs: list[Run]) -> tuple[str, bool]:
        return rs[0].config.modality.name, all(matches_published_v2(r) for r in rs)

    order = sorted(by_row, key=lambda k: (kind(by_row[k])[0] != "cloud", kind(by_row[k])[1], k))
    rows = []
    for label in order:
        rs = by_row[label]
        modality, published = kind(rs)
        head = head_of[modality]
        against = []
        for other in order:
            o_mod, o_pub = kind(by_row[other])
            # a published-recipe row against the same model on its own recipe, and the fused one against LiDAR only
            same_model = published and not o_pub and o_mod == modality
            fusion = published and o_pub and modality == "multimodal" and o_mod == "cloud"
            if same_model or fusion:
                cell = comparison_cell(rs, head, by_row[other], head_of[o_mod])
                against.append(f"− {other.split(' (')[0]}: {cell}")
        name = label.split(" (")[0]
        oxford = (
            f"{OXFORD_PUBLISHED[name]}, MinkLoc3D {OXFORD_PUBLISHED['MinkLoc3D']} (published: batch 2048, raw "
            "descriptors, 400 epochs)"
            if published and name in OXFORD_PUBLISHED
            else "—"
        )
        plateau = mean_std(plateau_gain(r.history) for r in rs if r.history)
        rows.append(
            [
                label,
                mean_std(_primary(r)["ar1p"] for r in rs),
                str(ar1_summary(rs, head)),
                "; ".join(against) or "—",
                plateau,
                oxford,
                str(len(rs)),
            ]
        )
    best = best_baselines(baselines or [])
    for head in ("cloud", "fused"):
        if head in best:
            b = best[head]
            rows.append(
                [
                    f"training-free {head} ({baseline_name(b)})",
                    f"{b.results[head]['ar1p']:.1f}",
                    f"{b.results[head]['ar1']:.1f}",
                    "—",
                    "—",
                    "—",
                    "—",
                ]
            )
    note = (
        "Each row: the model and its recipe (the batch, fixed or growing on active triplets, and the staged "
        "backward's chunks; the elements of one place per sampler group; the learning rate; L2-normalised (unit) "
        "or raw descriptors). AR@1: the model's own descriptor, mean ± std [95 % CI] over the runs; paired "
        "comparisons: this row minus the named one, " + PAIRED_NOTE + " Oxford: the MinkLoc3Dv2 paper's AR@1, "
        "shown only beside a row trained with the published recipe as far as this machine goes (the v2 loss and "
        "backbone, a fixed batch of ≥ 128 through the staged backward, LR 1e-3, several positives per anchor, "
        "unit descriptors), with MinkLoc3D's Oxford AR@1 on its own recipe; the published batch is 2048 with raw "
        "descriptors, which do not learn on this benchmark (docs/minkloc3dv2.md). val gain, last 20 %: the best "
        "validation AR@1 of the last 20 % of the epochs minus the best before them (history.json), mean ± std "
        "over the runs: above 1 point a run had not reached its plateau."
    )
    header = [
        "model (recipe)",
        "AR@1%",
        "AR@1",
        "paired comparison",
        "val gain, last 20 %",
        "Oxford AR@1 (published)",
        "runs",
    ]
    return _md(header, rows) + "\n\n" + note


def table_dropout(runs: list[Run]) -> str:
    """Modality dropout against the multi-head loss (and both, and neither): AR@1 of the fused descriptor and of each
    branch per row (`rows._dropout_row`), each row paired with the multi-head loss without dropout (the paper's)."""
    by_row: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        by_row[row_of("dropout", r)].append(r)
    ref_label = f"no dropout, {loss_weights_label(PAPER_LOSS_WEIGHTS)}"
    ref = by_row.get(ref_label)
    rows = []
    for label, rs in sorted(
        by_row.items(), key=lambda kv: (modality_dropout(kv[1][0]) is not None, loss_weights(kv[1][0]))
    ):
        vs = "reference" if label == ref_label else comparison_cell(rs, "fused", ref, "fused") if ref else "—"
        rows.append(
            [
                label,
                str(ar1_summary(rs, "fused")),
                vs,
                mean_std(r.results["cloud"]["ar1"] if r.results.get("cloud") else None for r in rs),
                mean_std(r.results["image"]["ar1"] if r.results.get("image") else None for r in rs),
                verdicts(rs),
                str(len(rs)),
            ]
        )
    note = (
        "Modality dropout (MinkLoc++v2's remedy for a dominating modality, `model.modality_dropout`): in training, "
        "each sample loses one modality from the fused descriptor with the given probability. AR@1: the fused "
        "descriptor, mean ± std [95 % CI]; paired against the multi-head loss without dropout (the paper's "
        "α = 0.5, β = 0), " + PAIRED_NOTE + " AR@1 D_PC / D_RGB: each branch's own descriptor of the same models. "
        "dominating: the diagnostics' verdict and in how many runs."
    )
    header = ["row", "AR@1", "vs " + ref_label, "AR@1 D_PC", "AR@1 D_RGB", "dominating", "runs"]
    return _md(header, rows) + "\n\n" + note


def table_procedure_sweep(runs: list[Run]) -> str:
    """Step 2 of the paper's procedure: per (α, β) of the tuning grids, the best validation AR@1 of the fused
    descriptor per seed (the objective) and the test AR@1 (shown, never used by the choice)."""
    rows = []
    for (a, b), rs in sorted(by_loss_weights(runs).items(), key=lambda kv: (kv[0][1] > 0, kv[0])):
        rs = sorted(rs, key=lambda r: int(r.seed))
        rows.append(
            [
                f"{a:g}",
                f"{b:g}",
                mean_std(r.results.get("val_ar1_best") for r in rs),
                ", ".join(
                    f"{float(r.results['val_ar1_best']):.1f}" if r.results.get("val_ar1_best") is not None else "—"
                    for r in rs
                ),
                str(ar1_summary(rs, "fused")),
                str(len(rs)),
            ]
        )
    note = (
        "val AR@1: the best validation AR@1 of the fused descriptor over the epochs (`results.json` "
        "val_ar1_best), mean ± std over seeds and per seed; the procedure chooses by it (docs/statistics.md). "
        "test AR@1: shown, not used."
    )
    return _md(["α", "β", "val AR@1 (objective)", "per seed", "test AR@1", "runs"], rows) + "\n\n" + note


def run_label(run: Run) -> str:
    """The learning-study lever of a run (``lever.name``), else its preset/experiment and seed."""
    lever = run.config.get("lever")
    if lever is not None and lever.get("name"):
        return str(lever.name)
    return f"{run.path.name} (seed {run.config.get('seed')})"


def table_learning(runs: list[Run]) -> str:
    """The learning study: per lever (mean over seeds), test AR@1 per head, best validation AR@1,
    its epoch, the validation gain over the last 20 % of the epochs, the last batch size, minutes."""
    groups: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        groups[run_label(r)].append(r)
    rows = []
    for label, rs in groups.items():

        def head(name: str) -> str:
            return mean_std(r.results[name]["ar1"] if r.results.get(name) else None for r in rs)

        hist = [r.history for r in rs if r.history]
        best_epoch = [int(np.argmax([h["val"].get("ar1", -1) for h in H])) for H in hist]
        minutes = [sum(h.get("seconds") or 0 for h in H) / 60 for H in hist]
        changes = str((rs[0].config.get("lever") or {}).get("changes", ""))
        rows.append(
            [
                label,
                changes,
                head("fused"),
                head("cloud"),
                head("image"),
                mean_std(r.results.get("val_ar1_best") for r in rs),
                mean_std(best_epoch),
                mean_std(plateau_gain(H) for H in hist),
                mean_std(H[-1].get("batch_size") for H in hist),
                mean_std(minutes),
                str(len(rs)),
            ]
        )
    return _md(
        [
            "lever",
            "change",
            "test AR@1 fused",
            "cloud",
            "image",
            "best val AR@1",
            "at epoch",
            "val gain, last 20 %",
            "last batch",
            "train min",
            "runs",
        ],
        rows,
    )


def table_runs(runs: list[Run]) -> str:
    """Any runs: AR@1 / AR@1% per descriptor."""
    rows = []
    for r in runs:
        cells = []
        for name in HEADS:
            res = r.results.get(name)
            cells.append(f"{res['ar1']:.1f} / {res['ar1p']:.1f}" if res else "—")
        rows.append([str(r.path), str(r.config.get("seed"))] + cells)
    return _md(["run", "seed", "fused AR@1 / AR@1%", "cloud", "image"], rows)


TABLES: dict[str, tuple[str, Callable[[list[Run]], str]]] = {
    "loss_weights": ("Loss weights and active triplets (paper Tab. III)", table_loss_weights),
    "modality": ("Modalities (paper Tab. IV)", table_modality),
    "pooling": ("Pooling (paper Tab. V)", table_pooling),
    "aggregation": ("Aggregation of the descriptors (paper Tab. VI)", table_aggregation),
    "optuna_loss_weights": ("Optuna study over the loss weights", table_optuna),
    "learning": ("Learning study: one lever at a time (docs/learning.md)", table_learning),
    "recipes": ("The MinkLoc3Dv2 recipe and MinkLoc++", table_recipes),
    # the same rows trained longer (preset=converged), a table of its own so budgets never share a row; its title
    # names the epochs its runs recorded ({epochs}: epochs_label)
    "recipes_converged": ("The MinkLoc3Dv2 recipe and MinkLoc++, {epochs}", table_recipes),
    # the paper's Tab. III and IV at the converged budget (preset=converged; docs/results/*_converged/plan.yaml)
    "modality_converged": ("Modalities (paper Tab. IV), converged", table_modality),
    "loss_weights_converged": ("Loss weights and active triplets (paper Tab. III), converged", table_loss_weights),
    # the MinkLoc3Dv2 recipe as published, as far as 2 CPU cores go (docs/results/recipes_v2_converged/plan.yaml)
    "recipes_v2_converged": (
        "The MinkLoc3Dv2 recipe as published (batch ≥ 128, LR 1e-3), converged",
        table_recipes_v2,
    ),
    # modality dropout against the multi-head loss (docs/results/dropout_converged/plan.yaml)
    "dropout_converged": ("Modality dropout and the multi-head loss, converged", table_dropout),
    # the paper's procedure (Sec. III-B): step 2's tuning grid, step 3's converged runs (reporting.procedure)
    TUNE_TABLE: ("The paper's procedure, step 2: tuning the non-dominating modality's weight", table_procedure_sweep),
    TRAIN_TABLE: ("The paper's procedure (Sec. III-B), converged", table_loss_weights),
}


def epochs_label(runs: list[Run]) -> str:
    """``"60 epochs"`` (``"40–60 epochs"`` when they differ): the ``trainer.max_epochs`` the runs recorded;
    ``"epochs not recorded"`` when none did."""
    epochs = sorted({int(e) for r in runs if (e := OmegaConf.select(r.config, "trainer.max_epochs")) is not None})
    if not epochs:
        return "epochs not recorded"
    return f"{epochs[0] if len(epochs) == 1 else f'{epochs[0]}–{epochs[-1]}'} epochs"


# the tables that put the training-free baselines among their rows
TABLES_WITH_FLOOR = (table_modality, table_recipes, table_recipes_v2)


def is_baseline(run: Run) -> bool:
    """A training-free baseline run (src/baseline.py) rather than a trained model."""
    return bool(run.results.get("baseline"))


def baseline_name(run: Run) -> str:
    return str(run.results["baseline"]["name"])


def best_baselines(baselines: list[Run]) -> dict[str, Run]:
    """Head (cloud / image / fused) -> the baseline run with the highest test AR@1 for it."""
    best: dict[str, Run] = {}
    for b in baselines:
        head = b.results["primary"]
        if head not in best or b.results[head]["ar1"] > best[head].results[head]["ar1"]:
            best[head] = b
    return best


def table_baselines(baselines: list[Run]) -> str:
    """Every training-free baseline: its head, AR@1, AR@1%, the parameters it was scored with."""
    best = {id(b) for b in best_baselines(baselines).values()}
    rows = []
    heads = [*BRANCHES, FUSED]  # the floors of the branches first
    for b in sorted(
        baselines,
        key=lambda b: (
            heads.index(b.results["primary"]) if b.results["primary"] in heads else 3,
            -b.results[b.results["primary"]]["ar1"],
        ),
    ):
        head = b.results["primary"]
        info = b.results["baseline"]
        params = ", ".join(f"{k} {v}" for k, v in info["params"].items() if not isinstance(v, dict))
        parts = "; ".join(f"{k}: {v['name']}" for k, v in info["params"].items() if isinstance(v, dict))
        tuned = f" (best of {len(info['tuning'])} on val)" if info.get("tuning") else ""
        mark = " (best)" if id(b) in best else ""
        rows.append(
            [
                f"{info['name']}{mark}",
                head,
                f"{b.results[head]['ar1']:.1f}",
                f"{b.results[head]['ar1p']:.1f}",
                "; ".join(x for x in (parts, params) if x) + tuned,
            ]
        )
    return _md(["training-free baseline", "descriptor", "AR@1", "AR@1%", "parameters"], rows)


def latest_per_baseline(baselines: list[Run]) -> list[Run]:
    """One run per (dataset, eval set, baseline name): the most recently written."""
    latest: dict[tuple, Run] = {}
    for b in sorted(baselines, key=lambda b: (b.path / RunDir.RESULTS).stat().st_mtime):
        latest[(b.results.get("dataset"), b.results.get("eval_set", "test"), baseline_name(b))] = b
    return list(latest.values())


def baselines_for(baselines: list[Run], dataset: str, num_queries: set[int]) -> list[Run]:
    """The baselines scored on the test set of ``dataset`` with the same number of evaluated queries."""
    out = []
    for b in baselines:
        if b.results.get("dataset") != dataset or b.results.get("eval_set", "test") != "test":
            continue
        if num_queries and b.results[b.results["primary"]]["num_queries"] not in num_queries:
            continue
        out.append(b)
    return out


SETUP_KEYS = ("data", "model", "trainer", "optimizer", "scheduler", "module", "loss")
VARIED_BY = {  # what each table varies: left out when comparing the setups of two runs
    "loss_weights": ("loss.alpha", "loss.beta"),
    "pooling": ("model.cloud.pooling", "model.image.pooling"),
    "aggregation": ("model.fusion",),
    # what a recipe sets (conf/experiment/minkloc3dv2.yaml, sweeps/sweep/claims_recipes.yaml): its loss (settings
    # only one loss has are left out by same_setup anyway), its cloud backbone, its batches and their staged
    # backward, and unit descriptors
    "recipes": (
        "loss._target_",
        "model.cloud.backbone",
        "data.loader.batch_size",
        "data.loader.val_batch_size",
        "module.batch_split_size",
        "model.normalize_descriptors",
        "model.cloud.normalize",
        "model.image.normalize",
    ),
}
# the test set's construction, whose layout in the config moved between versions of the suite: two runs are
# compared on it by the dataset's name (data.name, part of the setup) and the number of test queries instead
TEST_SET_KEYS = ("data.generator.", "data.benchmark.")


def setup_of(run: Run, varied: tuple[str, ...] = ()) -> dict:
    """What a run was trained with, minus the seed and the ``varied`` dotted keys: the config's data, model,
    trainer, optimiser, scheduler, module and loss sections, interpolations unresolved."""
    cfg = OmegaConf.to_container(run.config, resolve=False)
    setup = {k: cfg.get(k) for k in SETUP_KEYS}
    for key in varied:
        *parents, leaf = key.split(".")
        node = setup
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(leaf, None)
    return setup


_SECTION = object()  # the value of a key that holds a section: a section and a value (e.g. None) differ


def _leaves(node: object, prefix: str = "") -> dict[str, object]:
    """A nested config section as ``{dotted key: value}``, each section itself included; lists are values."""
    if not isinstance(node, dict):
        return {prefix[:-1]: node}
    out: dict[str, object] = {prefix[:-1]: _SECTION} if prefix else {}
    for k, v in node.items():
        out.update(_leaves(v, f"{prefix}{k}."))
    return out


def _test_queries(run: Run) -> int | None:
    head = run.results.get(run.results.get("primary", FUSED))
    return head.get("num_queries") if isinstance(head, dict) else None


def same_setup(a: Run, b: Run, varied: tuple[str, ...] = ()) -> bool:
    """Whether two runs were trained alike up to the ``varied`` dotted keys and tested on the same test set.

    Every setting both configs have must agree (:func:`setup_of`, interpolations unresolved), the test set is
    told by ``data.name`` and its query count. A setting only one of them has was added to the suite between
    the two runs; the suite adds settings with defaults that keep the earlier behaviour (the element cache,
    the quantiser choice, batch splitting: each tested to give the same batches or gradients), so it does not
    tell the runs apart."""
    la, lb = _leaves(setup_of(a, varied)), _leaves(setup_of(b, varied))
    shared = [k for k in la.keys() & lb.keys() if not k.startswith(TEST_SET_KEYS)]
    return all(la[k] == lb[k] for k in shared) and _test_queries(a) == _test_queries(b)


def _borrow(table: list[Run], donors: list[Run], name: str) -> list[Run]:
    """The donor runs trained with the setup of one of ``table``'s runs (:func:`same_setup`), up to what table
    ``name`` varies."""
    return [d for d in donors if any(same_setup(d, r, VARIED_BY[name]) for r in table)]


def shared_rows(tables: Mapping[str, list[Run]]) -> dict[str, list[Run]]:
    """The tables, with the row of the paper's choice taken from the modality table when a sweep did not run it
    and the modality table's runs were trained with the same setup (in the paper, one model is Tab. III's
    alpha = 0.5 row, Tab. IV's RGB + 3D row and Tab. V's GeM row):
    loss weights (alpha = 0.5, beta = 0) from the RGB + 3D runs, 3D / RGB pooling GeM from the 3D / RGB runs,
    plain concatenation from the RGB + 3D runs; and the recipe table's MinkLoc3D / MinkLoc++ rows from the 3D /
    RGB + 3D runs trained alike up to the recipe's pieces."""
    out = {k: list(v) for k, v in tables.items()}
    mod = out.get("modality")
    if not mod:
        return out
    lw = out.get("loss_weights")
    if lw and PAPER_LOSS_WEIGHTS not in by_loss_weights(lw):
        out["loss_weights"] = lw + _borrow(
            lw,
            [
                r
                for r in mod
                if r.config.modality.name == "multimodal"
                and (float(r.config.loss.alpha), float(r.config.loss.beta)) == PAPER_LOSS_WEIGHTS
            ],
            "loss_weights",
        )
    rec = out.get("recipes")
    v1 = [r for r in rec or [] if not uses_v2_recipe(r) and not uses_v2_backbone(r)]
    if rec and not v1:
        donors = [
            r
            for r in mod
            if r.config.modality.name in ("cloud", "multimodal") and not uses_v2_recipe(r) and not uses_v2_backbone(r)
        ]
        out["recipes"] = rec + _borrow(rec, donors, "recipes")
    pool = out.get("pooling")
    for modality in ("cloud", "image"):
        if not pool:
            break
        rows = [r for r in pool if r.config.modality.name == modality]
        if rows and not any(_pooling(r) == PAPER_POOLING for r in rows):
            out["pooling"] = out["pooling"] + _borrow(
                rows, [r for r in mod if r.config.modality.name == modality and _pooling(r) == PAPER_POOLING], "pooling"
            )
    agg = out.get("aggregation")
    if agg and PAPER_AGGREGATION not in {_fusion(r) for r in agg}:
        out["aggregation"] = agg + _borrow(
            agg,
            [r for r in mod if r.config.modality.name == "multimodal" and _fusion(r) == PAPER_AGGREGATION],
            "aggregation",
        )
    return out


def shared_rows_by_budget(tables: Mapping[str, list[Run]]) -> dict[str, list[Run]]:
    """`shared_rows` within each budget: the ``*_converged`` tables share rows among themselves (the converged
    RGB + 3D model is the converged Tab. III's alpha = 0.5 row), never with the 12-epoch tables."""
    out: dict[str, list[Run]] = {}
    base = {k: v for k, v in tables.items() if not k.endswith(CONVERGED)}
    converged = {k.removesuffix(CONVERGED): v for k, v in tables.items() if k.endswith(CONVERGED)}
    out.update(shared_rows(base))
    out.update({f"{k}{CONVERGED}": v for k, v in shared_rows(converged).items()})
    return out


def with_sources(tables: Mapping[str, list[Run]], plans: Iterable[Plan]) -> dict[str, list[Run]]:
    """The tables (of one dataset), each planned arm that takes its runs ``from`` another table's arm
    (`plans.Arm.source`: trained once for both) given them: the source table's runs of that row with one of the
    arm's planned seeds, each run once (a row `shared_rows` already took is not added twice)."""
    out = {k: list(v) for k, v in tables.items()}
    for plan in plans:
        for arm in plan.arms:
            if arm.source is None:
                continue
            table, row = arm.source
            have = {r.path.resolve() for r in out.get(plan.table, [])}
            donors = [
                r
                for r in out.get(table, [])
                if r.seed is not None
                and int(r.seed) in arm.seeds
                and r.path.resolve() not in have
                and row_of(table, r) == row
            ]
            if donors:
                out.setdefault(plan.table, []).extend(donors)
    return out


def planned_tables(
    by_table: Mapping[tuple[str, str], list[Run]], plans: list[Plan]
) -> dict[tuple[str, str], list[Run]]:
    """(table, dataset) -> runs, with the rows shared between tables of one budget (`shared_rows_by_budget`) and the
    planned arms' runs from other tables (`with_sources`), per dataset."""
    out = dict(by_table)
    for dataset in {d for _, d in by_table} | {p.dataset for p in plans}:
        tables = shared_rows_by_budget({t: rs for (t, d), rs in by_table.items() if d == dataset})
        tables = with_sources(tables, [p for p in plans if p.dataset == dataset])
        out.update({(t, dataset): rs for t, rs in tables.items()})
    return out


def choice_of(tables: Mapping[tuple[str, str], list[Run]], plans: list[Plan]) -> Choice:
    """The paper's procedure's steps 1 and 2 (`procedure.procedure_choice`) from the planned tables, with step 3's
    plan checked against the choice (`procedure.check_procedure_plan`)."""
    by_name = {p.table: p for p in plans}
    planned = {t: rs for (t, d), rs in tables.items() if by_name.get(t) and by_name[t].dataset == d}
    choice = procedure_choice(planned, by_name)
    if TRAIN_TABLE in by_name:
        check_procedure_plan(by_name[TRAIN_TABLE], choice)
    return choice


def procedure_text(choice: Choice) -> str:
    """The procedure's three steps as far as they are decided: one line each."""
    return (
        "The paper's procedure (Sec. III-B; the rule: docs/statistics.md):\n\n- "
        + choice.diagnosis
        + "\n- "
        + choice.tuning
        + "\n- "
        + choice.training
    )


def _exploratory_table(table: str, runs: list[Run]) -> str:
    """Markdown: the runs beyond a table's plan, per row: seeds and AR@1 of the row's own descriptor."""
    rows: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        rows[row_of(table, r)].append(r)
    body = []
    for label, rs in sorted(rows.items()):
        head = rs[0].results.get("primary", "fused")
        seeds = ", ".join(str(s) for s in sorted(int(r.seed) if r.seed is not None else 0 for r in rs))
        body.append([label, seeds, mean_std(r.results[head]["ar1"] if r.results.get(head) else None for r in rs)])
    return _md(["row", "seeds", "AR@1"], body)


def plateau_line(table: str, runs: list[Run]) -> str:
    """One line per table: per row, how many seeds meet the plateau criterion (the best validation AR@1 of the
    last 20 % of epochs at most ``PLATEAU_POINTS`` above the best before), with each seed's gain."""
    rows: dict[str, list[tuple[int, float]]] = defaultdict(list)
    for r in runs:
        gain = plateau_gain(r.history) if r.history else None
        if gain is not None:
            rows[row_of(table, r)].append((int(r.seed) if r.seed is not None else 0, gain))
    if not rows:
        return ""
    parts = []
    for label, gains in sorted(rows.items()):
        met = sum(g <= PLATEAU_POINTS for _, g in gains)
        each = ", ".join(f"seed {s}: {g:+.1f}" for s, g in sorted(gains))
        parts.append(f"{label} {met} of {len(gains)} ({each})")
    return (
        f"Plateau (validation AR@1 of the last 20 % of the epochs at most {PLATEAU_POINTS:g} point above the best "
        "before; a seed that misses it was still learning at the end of its budget): " + "; ".join(parts) + "."
    )


def report(runs: list[Run], plans: list[Plan] | None = None) -> str:
    """Markdown: one section per table found among the runs (datasets kept apart), each followed by the
    training-free baselines of its dataset and test set. A table with a plan (``plans``, default `find_plans`)
    shows its planned runs, the runs beyond the plan in a table of their own (exploratory), and its budget; a
    plan without runs yet gets a line with its progress."""
    towns, runs = split_towns(runs)  # the refined protocol on the generated towns: a table of its own, last
    plans = find_plans(runs) if plans is None else plans
    plan_of = {(p.table, p.dataset): p for p in plans}
    baselines = latest_per_baseline([r for r in runs if is_baseline(r)])
    learned = [r for r in runs if not is_baseline(r)]
    by_table: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in learned:
        table = (r.config.get("ablation") or {}).get("table")
        by_table[(table or "runs", r.results.get("dataset", ""))].append(r)
    by_table = defaultdict(list, planned_tables(by_table, plans))
    procedure = choice_of(by_table, plans) if any(p.table in (TUNE_TABLE, TRAIN_TABLE) for p in plans) else None
    parts = []
    for (table, dataset), rs in sorted(by_table.items(), key=lambda kv: (kv[0][0] == "runs", kv[0])):
        if not rs:
            continue
        title, fn = TABLES.get(table, ("Runs", table_runs))
        title = title.format(epochs=epochs_label(rs)) if "{epochs}" in title else title
        plan = plan_of.get((table, dataset))
        planned, exploratory = plan.split(rs) if plan else (rs, [])
        queries = {
            res["num_queries"]
            for r in rs
            for k, res in r.results.items()
            if isinstance(res, dict) and "num_queries" in res
        }
        floor = baselines_for(baselines, dataset, queries)
        body = fn(planned, floor) if fn in TABLES_WITH_FLOOR else fn(planned)
        if plan is not None and plan.preset.startswith("converged") and (line := plateau_line(table, planned)):
            body += "\n\n" + line
        if exploratory:
            body += "\n\nExploratory runs, beyond the plan (in no comparison above):\n\n" + _exploratory_table(
                table, exploratory
            )
        if procedure is not None and table in (TUNE_TABLE, TRAIN_TABLE):
            body += "\n\n" + procedure_text(procedure)
        if floor:
            body += "\n\nTraining-free baselines on the same test set:\n\n" + table_baselines(floor)
        what = (
            (
                f"{plan.budget}, {len(planned)} planned runs"
                + (f" (+{len(exploratory)} exploratory)" if exploratory else "")
                + (f", {plan.progress}" if not plan.complete else "")
            )
            if plan
            else f"{len(rs)} runs"
        )
        parts.append(f"### {title} — {dataset or 'unknown dataset'}, {what}\n\n{body}")
    for p in plans:
        if not by_table.get((p.table, p.dataset)):
            title = TABLES.get(p.table, (p.table, None))[0]
            if "{epochs}" in title:
                title = title.format(epochs=f"{p.epochs} epochs" if p.epochs else "epochs per plan")
            text = (
                f"### {title} — {p.dataset}, {p.budget}: planned, {p.progress}\n\n"
                f"The plan, its arms and their commands: `{Path(os.path.relpath(p.path))}`."
            )
            if procedure is not None and p.table in (TUNE_TABLE, TRAIN_TABLE):
                text += "\n\n" + procedure_text(procedure)
            parts.append(text)
    if baselines and not learned:
        for dataset in sorted({b.results.get("dataset", "") for b in baselines}):
            bs = [b for b in baselines if b.results.get("dataset", "") == dataset]
            parts.append(f"### Training-free baselines — {dataset or 'unknown dataset'}\n\n{table_baselines(bs)}")
    if towns:
        parts.append(towns_section(towns))
    return "\n\n".join(parts) + "\n"


def floor_table(results: dict, dataset: str, eval_set: str, log_dir: str | Path) -> str:
    """Text table of a trained model's results (descriptor -> RecallResult) beside the best training-free
    baseline of each descriptor found under ``<log_dir>/baseline`` for the same dataset and test set, with
    the ratio learned / baseline; a hint with the command when none was run."""
    root = Path(log_dir) / "baseline"
    found = [r for r in find_runs([root]) if is_baseline(r)] if root.is_dir() else []
    queries = {int(r.num_queries) for r in results.values()}
    same_set = {id(b) for b in baselines_for(found, dataset, queries)}
    floor = best_baselines(
        [b for b in latest_per_baseline(found) if id(b) in same_set and b.results.get("eval_set", "test") == eval_set]
    )
    if not floor:
        return (
            "training-free floor: no baseline run for this test set yet; "
            "python src/baseline.py -m baseline=bev_grid,scan_context,tiny_image,hog,fused"
        )
    lines = [f"{'descriptor':<10} {'AR@1':>7} {'floor':>7}  {'ratio':>6}  training-free baseline (src/baseline.py)"]
    for name, r in results.items():
        b = floor.get(name)
        if b is None:
            continue
        f = float(b.results[name]["ar1"])
        ratio = f"{r.ar1 / f:5.2f}x" if f > 0 else "   inf"
        lines.append(f"{name:<10} {r.ar1:7.2f} {f:7.2f}  {ratio:>6}  {baseline_name(b)}")
    return "\n".join(lines)
