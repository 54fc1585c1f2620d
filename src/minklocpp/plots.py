"""Figures of a loss-weight table (``src/report.py --plots DIR``): the dominating-modality diagnostics per epoch."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from minklocpp.runs import Run

if TYPE_CHECKING:
    from matplotlib.figure import Figure

HEAD_STYLE = {"cloud": ("PC (cloud)", "tab:blue"), "image": ("RGB (image)", "tab:orange")}


def _per_epoch(runs: list[Run], split: str, head: str) -> tuple[np.ndarray, np.ndarray]:
    """Epochs (E,) and the mean over ``runs`` of the active-triplet fraction in % (E,); epochs some run lacks are left out."""
    series = []
    for r in runs:
        epochs = (r.diagnostics or {}).get("epochs", [])
        series.append({e["epoch"]: e[f"{split}_active_fraction"][head] for e in epochs if head in e.get(f"{split}_active_fraction", {})})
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

    from minklocpp.report import by_loss_weights, verdicts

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
