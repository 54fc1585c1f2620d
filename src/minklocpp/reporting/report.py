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
from minklocpp.reporting.plans import Plan, find_plans
from minklocpp.reporting.rows import (  # noqa: F401  (re-exported: the claims and notebooks read them here)
    CONVERGED, MODALITY_LABEL, POOLING_LABEL, RECIPE_ROWS, V2_BACKBONE_PLANES, _fusion, _pooling, by_loss_weights, by_recipe,
    row_of, uses_v2_backbone, uses_v2_recipe,
)
from minklocpp.reporting.runs import Run, find_runs
from minklocpp.reporting.statistics import format_p

# The paper's chosen configuration of each table: the reference of its paired comparisons.
PAPER_LOSS_WEIGHTS = (0.5, 0.0)
PAPER_POOLING = "GeM"
PAPER_AGGREGATION = ("Concatenation", "-")
PAIRED_NOTE = ("differences in AR@1 points with the 95 % t-interval over seeds (seeds × places, docs/statistics.md), "
               "its p-value and in how many seeds the difference has the mean's sign; better / worse when the interval "
               "excludes 0, each comparison on its own (the claims table corrects a table's claims for multiplicity).")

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
        return [100 * d["final"][split].get(head) if d and d["final"][split].get(head) is not None else None
                for d in (r.diagnostics for r in rs)]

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
        vs = "reference" if (a, b) == PAPER_LOSS_WEIGHTS else comparison_cell(rs, "fused", ref, "fused") if ref else "—"
        rows.append([f"{a:g}", f"{b:g}", mean_std(act(rs, "train", "cloud")), mean_std(act(rs, "train", "image")), mean_std(diff(rs, "train")),
                     mean_std(act(rs, "val", "cloud")), mean_std(act(rs, "val", "image")), mean_std(diff(rs, "val")),
                     str(ar1_summary(rs, "fused")), vs, mean_std(head_ar1(rs, "cloud")), mean_std(head_ar1(rs, "image")),
                     verdicts(rs), str(len(rs))])
    header = ["α", "β", "train D_PC", "train D_RGB", "train RGB−PC", "val D_PC", "val D_RGB", "val RGB−PC",
              "AR@1", "vs α = 0.5, β = 0", "AR@1 D_PC", "AR@1 D_RGB", "dominating", "runs"]
    note = ("Active triplets: % of the mined triplets with non-zero loss at the end of training (last epoch). "
            "AR@1: the fused descriptor, mean ± std [95 % CI]; " + PAIRED_NOTE + " AR@1 D_PC / D_RGB: the unimodal "
            "descriptors of the same models. dominating: the diagnostics' verdict (RGB = image, PC = cloud) and in "
            "how many of the runs.")
    return _md(header, rows) + "\n\n" + note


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
        vs = "reference" if m == "multimodal" else f"RGB + 3D − this: {comparison_cell(ref, 'fused', groups[m], head)}" if ref else "—"
        rows.append([MODALITY_LABEL.get(m, m), mean_std(_primary(r)["ar1p"] for r in groups[m]), str(ar1_summary(groups[m], head)), vs, str(len(groups[m]))])
        if head in best:
            b = best[head]
            rows.append([f"{MODALITY_LABEL.get(m, m)}, training-free ({baseline_name(b)})", f"{b.results[head]['ar1p']:.1f}", f"{b.results[head]['ar1']:.1f}",
                         f"learned − this: {comparison_cell(groups[m], head, b, head)}", "—"])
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
    return (_md([""] + cols, rows) + f"\n\nPaired against {PAPER_POOLING} (the paper's choice), AR@1 points: " + PAIRED_NOTE
            + "\n\n" + _md([""] + cols, versus))


def table_aggregation(runs: list[Run]) -> str:
    """Tab. VI: AR@1 of the fused descriptor per aggregation (concatenation / addition, then - / FC / MLP)."""
    cells: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in runs:
        cells[_fusion(r)].append(r)
    cols = [c for c in ("-", "FC", "MLP") if any(k[1] == c for k in cells)]
    kinds = [k for k in ("Concatenation", "Addition") if any(x[0] == k for x in cells)]
    rows = [[k] + [str(ar1_summary(cells.get((k, c), []), "fused")) for c in cols] for k in kinds]
    versus = [[k] + [_versus(cells, (k, c), PAPER_AGGREGATION, "fused") for c in cols] for k in kinds]
    return (_md([""] + cols, rows) + "\n\nPaired against plain concatenation (the paper's choice), AR@1 points: " + PAIRED_NOTE
            + "\n\n" + _md([""] + cols, versus))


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
    return [(float(r.results["val_ar1_best"]), float(r.results["fused"]["ar1"])) for r in runs
            if r.results.get("val_ar1_best") is not None and (r.results.get("fused") or {}).get("ar1") is not None]


def spearman_permutation(x: list[float], y: list[float], n_resamples: int = 20000) -> tuple[float, float]:
    """(Spearman rho, two-sided permutation p) of paired values: exact over all n! pairings when n! <= n_resamples,
    else a Monte-Carlo permutation test with a fixed seed (p >= 1 / (n_resamples + 1)). scipy's default p for
    Spearman is a t approximation that gives p ~ 1e-24 for a perfect order of 5 trials; the exact p is 2 / 120."""
    def rho(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
        ra, rb = stats.rankdata(a, axis=axis), stats.rankdata(b, axis=axis)
        ra, rb = ra - ra.mean(axis=axis, keepdims=True), rb - rb.mean(axis=axis, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            return (ra * rb).sum(axis=axis) / np.sqrt((ra ** 2).sum(axis=axis) * (rb ** 2).sum(axis=axis))

    xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    observed = float(rho(xa, ya))
    if math.isnan(observed):
        return math.nan, math.nan
    # one sample permuted against the other fixed: n! pairings (two samples would give (n!)^2, all alike)
    res = stats.permutation_test((xa,), lambda a, axis=-1: rho(a, np.broadcast_to(ya, a.shape), axis),
                                 permutation_type="pairings", vectorized=True, n_resamples=n_resamples,
                                 alternative="two-sided", random_state=0)
    return observed, float(res.pvalue)


def table_optuna(runs: list[Run]) -> str:
    """Trials of an Optuna study over (alpha, beta): best validation AR@1 (the objective) and test AR@1."""
    rows = sorted(([f"{float(r.config.loss.alpha):.3f}", f"{float(r.config.loss.beta):.3f}",
                    f"{r.results.get('val_ar1_best') or float('nan'):.1f}", f"{r.results['fused']['ar1']:.1f}", f"{r.results['fused']['ar1p']:.1f}"]
                   for r in runs), key=lambda row: -float(row[2]) if row[2] != "nan" else 0.0)
    best = rows[0] if rows else None
    head = f"{len(runs)} trials; best: α = {best[0]}, β = {best[1]} (validation AR@1 {best[2]})" if best else ""
    pairs = trial_points(runs)
    if len(pairs) >= 3:
        rho, p = spearman_permutation([v for v, _ in pairs], [t for _, t in pairs])
        head += (f"; rank correlation of the objective with test AR@1: Spearman ρ = {rho:.2f} (permutation {format_p(p)}, "
                 f"{len(pairs)} trials)"
                 if not math.isnan(rho) else "; rank correlation undefined (constant objective or test AR@1)")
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
        cells = [f"− {labels[k]}: {comparison_cell(rs, head, groups[k], head_of[k[0]])}" for k in against if groups.get(k)]
        rows.append([label, mean_std(_primary(r)["ar1p"] for r in rs), str(ar1_summary(rs, head)), "; ".join(cells) or "—", str(len(rs))])
    best = best_baselines(baselines or [])
    for head in ("cloud", "fused"):
        if head in best:
            b = best[head]
            rows.append([f"training-free {head} ({baseline_name(b)})", f"{b.results[head]['ar1p']:.1f}", f"{b.results[head]['ar1']:.1f}", "—", "—"])
    note = ("AR@1: the model's own descriptor (fused for the multimodal models), mean ± std [95 % CI] over the runs; paired "
            "comparisons: this model minus the named one, " + PAIRED_NOTE + " The v2 backbone: the wider ECA-FPN; the v2 "
            "training: truncated Smooth-AP on fixed batches (docs/minkloc3dv2.md; the runs' batch size and descriptor "
            "normalisation are in their configs).")
    return _md(["model", "AR@1%", "AR@1", "paired comparison", "runs"], rows) + "\n\n" + note


def run_label(run: Run) -> str:
    """The learning-study lever of a run (``lever.name``), else its preset/experiment and seed."""
    lever = run.config.get("lever")
    if lever is not None and lever.get("name"):
        return str(lever.name)
    return f"{run.path.name} (seed {run.config.get('seed')})"


def plateau_gain(history: list[dict], key: str = "ar1") -> float | None:
    """Gain of validation ``key`` (primary) over the last 20 % of the epochs: best of the whole run minus
    best before that stretch (points); None with fewer than 5 epochs."""
    vals = [h["val"].get(key) for h in history if h.get("val", {}).get(key) is not None]
    if len(vals) < 5:
        return None
    cut = len(vals) - max(1, round(0.2 * len(vals)))
    return float(max(vals) - max(vals[:cut]))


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
        rows.append([label, changes, head("fused"), head("cloud"), head("image"),
                     mean_std(r.results.get("val_ar1_best") for r in rs), mean_std(best_epoch),
                     mean_std(plateau_gain(H) for H in hist), mean_std(H[-1].get("batch_size") for H in hist),
                     mean_std(minutes), str(len(rs))])
    return _md(["lever", "change", "test AR@1 fused", "cloud", "image", "best val AR@1", "at epoch", "val gain, last 20 %",
                "last batch", "train min", "runs"], rows)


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
}


def epochs_label(runs: list[Run]) -> str:
    """``"60 epochs"`` (``"40–60 epochs"`` when they differ): the ``trainer.max_epochs`` the runs recorded;
    ``"epochs not recorded"`` when none did."""
    epochs = sorted({int(e) for r in runs if (e := OmegaConf.select(r.config, "trainer.max_epochs")) is not None})
    if not epochs:
        return "epochs not recorded"
    return f"{epochs[0] if len(epochs) == 1 else f'{epochs[0]}–{epochs[-1]}'} epochs"


# the tables that put the training-free baselines among their rows
TABLES_WITH_FLOOR = (table_modality, table_recipes)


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
    for b in sorted(baselines, key=lambda b: (heads.index(b.results["primary"]) if b.results["primary"] in heads else 3,
                                              -b.results[b.results["primary"]]["ar1"])):
        head = b.results["primary"]
        info = b.results["baseline"]
        params = ", ".join(f"{k} {v}" for k, v in info["params"].items() if not isinstance(v, dict))
        parts = "; ".join(f"{k}: {v['name']}" for k, v in info["params"].items() if isinstance(v, dict))
        tuned = f" (best of {len(info['tuning'])} on val)" if info.get("tuning") else ""
        mark = " (best)" if id(b) in best else ""
        rows.append([f"{info['name']}{mark}", head, f"{b.results[head]['ar1']:.1f}", f"{b.results[head]['ar1p']:.1f}",
                     "; ".join(x for x in (parts, params) if x) + tuned])
    return _md(["training-free baseline", "descriptor", "AR@1", "AR@1%", "parameters"], rows)


def latest_per_baseline(baselines: list[Run]) -> list[Run]:
    """One run per (dataset, eval set, baseline name): the most recently written."""
    latest: dict[tuple, Run] = {}
    for b in sorted(baselines, key=lambda b: (b.path / "results.json").stat().st_mtime):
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
        "loss._target_", "model.cloud.backbone", "data.loader.batch_size", "data.loader.val_batch_size",
        "module.batch_split_size", "model.normalize_descriptors", "model.cloud.normalize", "model.image.normalize",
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
        out["loss_weights"] = lw + _borrow(lw, [r for r in mod if r.config.modality.name == "multimodal"
                                                and (float(r.config.loss.alpha), float(r.config.loss.beta)) == PAPER_LOSS_WEIGHTS], "loss_weights")
    rec = out.get("recipes")
    v1 = [r for r in rec or [] if not uses_v2_recipe(r) and not uses_v2_backbone(r)]
    if rec and not v1:
        donors = [r for r in mod if r.config.modality.name in ("cloud", "multimodal") and not uses_v2_recipe(r) and not uses_v2_backbone(r)]
        out["recipes"] = rec + _borrow(rec, donors, "recipes")
    pool = out.get("pooling")
    for modality in ("cloud", "image"):
        if not pool:
            break
        rows = [r for r in pool if r.config.modality.name == modality]
        if rows and not any(_pooling(r) == PAPER_POOLING for r in rows):
            out["pooling"] = out["pooling"] + _borrow(rows, [r for r in mod if r.config.modality.name == modality and _pooling(r) == PAPER_POOLING], "pooling")
    agg = out.get("aggregation")
    if agg and PAPER_AGGREGATION not in {_fusion(r) for r in agg}:
        out["aggregation"] = agg + _borrow(agg, [r for r in mod if r.config.modality.name == "multimodal" and _fusion(r) == PAPER_AGGREGATION], "aggregation")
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


def report(runs: list[Run], plans: list[Plan] | None = None) -> str:
    """Markdown: one section per table found among the runs (datasets kept apart), each followed by the
    training-free baselines of its dataset and test set. A table with a plan (``plans``, default `find_plans`)
    shows its planned runs, the runs beyond the plan in a table of their own (exploratory), and its budget; a
    plan without runs yet gets a line with its progress."""
    plans = find_plans(runs) if plans is None else plans
    plan_of = {(p.table, p.dataset): p for p in plans}
    baselines = latest_per_baseline([r for r in runs if is_baseline(r)])
    learned = [r for r in runs if not is_baseline(r)]
    by_table: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for r in learned:
        table = (r.config.get("ablation") or {}).get("table")
        by_table[(table or "runs", r.results.get("dataset", ""))].append(r)
    for dataset in {d for _, d in by_table}:
        tables = shared_rows_by_budget({t: rs for (t, d), rs in by_table.items() if d == dataset})
        by_table.update({(t, dataset): rs for t, rs in tables.items()})
    parts = []
    for (table, dataset), rs in sorted(by_table.items(), key=lambda kv: (kv[0][0] == "runs", kv[0])):
        title, fn = TABLES.get(table, ("Runs", table_runs))
        title = title.format(epochs=epochs_label(rs)) if "{epochs}" in title else title
        plan = plan_of.get((table, dataset))
        planned, exploratory = plan.split(rs) if plan else (rs, [])
        queries = {res["num_queries"] for r in rs for k, res in r.results.items() if isinstance(res, dict) and "num_queries" in res}
        floor = baselines_for(baselines, dataset, queries)
        body = fn(planned, floor) if fn in TABLES_WITH_FLOOR else fn(planned)
        if exploratory:
            body += ("\n\nExploratory runs, beyond the plan (in no comparison above):\n\n"
                     + _exploratory_table(table, exploratory))
        if floor:
            body += "\n\nTraining-free baselines on the same test set:\n\n" + table_baselines(floor)
        what = (f"{plan.budget}, {len(planned)} planned runs" + (f" (+{len(exploratory)} exploratory)" if exploratory else "")
                + (f", {plan.progress}" if not plan.complete else "")) if plan else f"{len(rs)} runs"
        parts.append(f"### {title} — {dataset or 'unknown dataset'}, {what}\n\n{body}")
    for p in plans:
        if (p.table, p.dataset) not in by_table:
            title = TABLES.get(p.table, (p.table, None))[0]
            parts.append(f"### {title} — {p.dataset}, {p.budget}: planned, {p.progress}\n\n"
                         f"The plan, its arms and their commands: `{Path(os.path.relpath(p.path))}`.")
    if baselines and not learned:
        for dataset in sorted({b.results.get("dataset", "") for b in baselines}):
            bs = [b for b in baselines if b.results.get("dataset", "") == dataset]
            parts.append(f"### Training-free baselines — {dataset or 'unknown dataset'}\n\n{table_baselines(bs)}")
    return "\n\n".join(parts) + "\n"


def floor_table(results: dict, dataset: str, eval_set: str, log_dir: str | Path) -> str:
    """Text table of a trained model's results (descriptor -> RecallResult) beside the best training-free
    baseline of each descriptor found under ``<log_dir>/baseline`` for the same dataset and test set, with
    the ratio learned / baseline; a hint with the command when none was run."""
    root = Path(log_dir) / "baseline"
    found = [r for r in find_runs([root]) if is_baseline(r)] if root.is_dir() else []
    queries = {int(r.num_queries) for r in results.values()}
    same_set = {id(b) for b in baselines_for(found, dataset, queries)}
    floor = best_baselines([b for b in latest_per_baseline(found) if id(b) in same_set and b.results.get("eval_set", "test") == eval_set])
    if not floor:
        return ("training-free floor: no baseline run for this test set yet; "
                "python src/baseline.py -m baseline=bev_grid,scan_context,tiny_image,hog,fused")
    lines = [f"{'descriptor':<10} {'AR@1':>7} {'floor':>7}  {'ratio':>6}  training-free baseline (src/baseline.py)"]
    for name, r in results.items():
        b = floor.get(name)
        if b is None:
            continue
        f = float(b.results[name]["ar1"])
        ratio = f"{r.ar1 / f:5.2f}x" if f > 0 else "   inf"
        lines.append(f"{name:<10} {r.ar1:7.2f} {f:7.2f}  {ratio:>6}  {baseline_name(b)}")
    return "\n".join(lines)
