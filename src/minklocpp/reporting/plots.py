"""Figures (matplotlib, headless): the recall curve of one evaluation (TensorBoard), and from run directories
(``src/report.py --plots DIR``) the learning curves, the dominating-modality diagnostics per epoch and the
Optuna study's objective against test AR@1."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from minklocpp.io import atomic_write
from minklocpp.reporting.report import (
    best_baselines,
    by_loss_weights,
    is_baseline,
    latest_per_baseline,
    run_label,
    trial_points,
    verdicts,
)
from minklocpp.reporting.runs import Run

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from minklocpp.evaluation.protocol import RecallResult

COLOURS = {"fused": "tab:purple", "cloud": "tab:blue", "image": "tab:orange"}


def recall_curve_figure(results: Mapping[str, RecallResult], title: str = "Average Recall@N") -> Figure:
    """Recall@1..25 per descriptor, one line each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
    for name, r in results.items():
        rec = list(r.recall_at_n)
        ax.plot(
            range(1, len(rec) + 1),
            rec,
            marker=".",
            label=f"{name} (AR@1 {r.ar1:.1f}, AR@1% {r.ar1p:.1f})",
            color=COLOURS.get(name),
        )
    ax.set_xlabel("N (top-N retrieved)")
    ax.set_ylabel("recall [%]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


HEAD_STYLE = {"cloud": ("PC (cloud)", "tab:blue"), "image": ("RGB (image)", "tab:orange")}


def _per_epoch(runs: list[Run], split: str, head: str) -> tuple[np.ndarray, np.ndarray]:
    """Epochs (E,) and the mean over ``runs`` of the active-triplet fraction in % (E,).

    Epochs that some run lacks are left out."""
    series = []
    for r in runs:
        epochs = (r.diagnostics or {}).get("epochs", [])
        series.append(
            {
                e["epoch"]: e[f"{split}_active_fraction"][head]
                for e in epochs
                if head in e.get(f"{split}_active_fraction", {})
            }
        )
    common = sorted(set.intersection(*(set(s) for s in series))) if series else []
    return np.array(common, dtype=int), np.array([100.0 * np.mean([s[e] for s in series]) for e in common])


def active_triplet_curves(runs: list[Run]) -> Figure:
    """One panel per (alpha, beta): active triplets (% of mined) of each unimodal head per epoch,
    train solid and validation dashed, mean over the seeds; the panel title gives the verdicts.

    Raises:
        ValueError: when no run has per-epoch diagnostics.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    groups = by_loss_weights([r for r in runs if (r.diagnostics or {}).get("epochs")])
    if not groups:
        raise ValueError("no run has per-epoch diagnostics (diagnostics.json with 'epochs')")
    keys = sorted(groups)
    fig, axes = plt.subplots(1, len(keys), figsize=(3.6 * len(keys), 3.2), sharey=True, squeeze=False)
    for ax, key in zip(axes[0], keys):
        rs = groups[key]
        for head, (label, colour) in HEAD_STYLE.items():
            for split, style in (("train", "-"), ("val", "--")):
                x, y = _per_epoch(rs, split, head)
                if x.size:
                    ax.plot(x, y, style, color=colour, label=f"{label} {split}")
        ax.set_title(f"α = {key[0]:g}, β = {key[1]:g}\ndominating: {verdicts(rs)}", fontsize=9)
        ax.set_xlabel("epoch")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("active triplets (% of mined)")
    axes[0][-1].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


HEADS_SHOWN = (("fused", "fused"), ("cloud", "cloud (PC)"), ("image", "image (RGB)"))


def learning_curves(runs: list[Run], baselines: dict[str, Run], label) -> Figure:  # noqa: ANN001 - label: Run -> str
    """One panel per descriptor (fused, cloud, image): validation AR@1 per epoch of every run (runs with
    the same label averaged over seeds), and the best training-free baseline of that descriptor on the
    validation set (its tuned setting) as a dashed horizontal line; test AR@1 of each are in the legend.

    Raises:
        ValueError: when no run has a learning curve (history.json).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[Run]] = {}
    for r in runs:
        if r.history:
            groups.setdefault(label(r), []).append(r)
    if not groups:
        raise ValueError("no run has a learning curve (history.json)")
    heads = [(h, t) for h, t in HEADS_SHOWN if any(h in r.results for rs in groups.values() for r in rs)]
    rows = len(groups) + 1
    fig, axes = plt.subplots(1, len(heads), figsize=(5.4 * len(heads), 3.6 + 0.17 * rows), squeeze=False)
    cmap = plt.get_cmap("tab20")
    colours = [cmap(i) for i in (0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 1, 3, 5, 7, 9, 11, 13, 15, 17, 19)]
    for ax, (head, title) in zip(axes[0], heads):
        for k, (name, rs) in enumerate(groups.items()):
            series = [
                {h["epoch"]: h["val"].get(f"ar1_{head}") for h in r.history if h["val"].get(f"ar1_{head}") is not None}
                for r in rs
            ]
            epochs = sorted(set.intersection(*(set(s) for s in series)))
            if not epochs:
                continue
            mean = [float(np.mean([s[e] for s in series])) for e in epochs]
            test = [r.results[head]["ar1"] for r in rs if r.results.get(head)]
            ax.plot(
                np.array(epochs) + 1,
                mean,
                marker=".",
                ms=3,
                lw=1.2,
                color=colours[k % len(colours)],
                ls="-" if k < len(colours) else "--",
                label=f"{name} (test {np.mean(test):.1f})" if test else name,
            )
        tuning = baselines[head].results["baseline"].get("tuning") if head in baselines else None
        if tuning:
            b = baselines[head]
            val = max(t["val_ar1"] for t in tuning)
            ax.axhline(
                val,
                color="black",
                ls="--",
                lw=1,
                label=f"training-free {b.results['baseline']['name']} "
                f"(val {val:.1f}, test {b.results[head]['ar1']:.1f})",
            )
        ax.set_title(f"{title}: validation AR@1 per epoch")
        ax.set_xlabel("epoch")
        ax.set_ylabel("AR@1 (%)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6.5, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=2, frameon=False)
    fig.tight_layout()
    return fig


def optuna_scatter(runs: list[Run], floor: Run | None = None) -> Figure:
    """The trials of an Optuna study: the objective (best validation AR@1 of the fused descriptor) against
    test AR@1, each trial labelled with its (alpha, beta), the best training-free fused baseline's test AR@1 as
    a dashed line; the title gives Spearman's rho.

    Raises:
        ValueError: with fewer than 2 trials that have both numbers.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy import stats

    pts = [(v, t, float(r.config.loss.alpha), float(r.config.loss.beta)) for r in runs for v, t in trial_points([r])]
    if len(pts) < 2:
        raise ValueError(f"an Optuna scatter needs at least 2 trials with a validation and a test AR@1, got {len(pts)}")
    val, test = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
    rho = stats.spearmanr(val, test)[0] if len(pts) >= 3 else float("nan")
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    ax.scatter(val, test, color=COLOURS["fused"], zorder=3)
    for v, t, a, b in pts:
        ax.annotate(f"α {a:.2f}, β {b:.2f}", (v, t), fontsize=6, xytext=(3, 3), textcoords="offset points")
    if floor is not None:
        ax.axhline(
            floor.results["fused"]["ar1"],
            color="black",
            ls="--",
            lw=1,
            label=f"training-free {floor.results['baseline']['name']} (test {floor.results['fused']['ar1']:.1f})",
        )
        ax.legend(fontsize=7, loc="lower right")
    ax.set_xlabel("objective: best validation AR@1 (fused)")
    ax.set_ylabel("test AR@1 (fused)")
    ax.set_title(f"{len(pts)} trials, Spearman ρ = {rho:.2f}", fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def write_plots(runs: list[Run], folder: Path) -> list[Path]:
    """``active_triplets_<dataset>.png`` in ``folder`` for each loss-weight table with per-epoch diagnostics,
    ``optuna_<dataset>.png`` for each Optuna study (:func:`optuna_scatter`), and ``learning_curves_<dataset>.png``
    for the runs with learning curves (history.json), one line per
    lever or run, with the training-free baselines of the dataset as horizontal lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learned = [r for r in runs if not is_baseline(r)]
    baselines = latest_per_baseline([r for r in runs if is_baseline(r)])
    curves: dict[str, list[Run]] = defaultdict(list)
    for r in learned:
        if r.history:
            curves[r.results.get("dataset") or "unknown"].append(r)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for dataset, rs in sorted(curves.items()):
        fig = learning_curves(
            rs, best_baselines([b for b in baselines if b.results.get("dataset") == dataset]), run_label
        )
        path = folder / f"learning_curves_{dataset}.png"
        atomic_write(path, lambda f, fig=fig: fig.savefig(f, format="png", dpi=110))
        plt.close(fig)
        written.append(path)

    by_dataset: dict[str, list[Run]] = defaultdict(list)
    for r in learned:
        if (r.config.get("ablation") or {}).get("table") == "loss_weights" and (r.diagnostics or {}).get("epochs"):
            by_dataset[r.results.get("dataset") or "unknown"].append(r)
    for dataset, rs in sorted(by_dataset.items()):
        fig = active_triplet_curves(rs)
        path = folder / f"active_triplets_{dataset}.png"
        atomic_write(path, lambda f, fig=fig: fig.savefig(f, format="png", dpi=110))
        plt.close(fig)
        written.append(path)

    studies: dict[str, list[Run]] = defaultdict(list)
    for r in learned:
        if (r.config.get("ablation") or {}).get("table") == "optuna_loss_weights":
            studies[r.results.get("dataset") or "unknown"].append(r)
    for dataset, rs in sorted(studies.items()):
        floor = best_baselines([b for b in baselines if b.results.get("dataset") == dataset]).get("fused")
        fig = optuna_scatter(rs, floor)
        path = folder / f"optuna_{dataset}.png"
        atomic_write(path, lambda f, fig=fig: fig.savefig(f, format="png", dpi=110))
        plt.close(fig)
        written.append(path)
    return written
