"""Figures of evaluation results (matplotlib, headless)."""

from __future__ import annotations

from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from minklocpp.evaluation.protocol import RecallResult  # noqa: E402

COLOURS = {"fused": "tab:purple", "cloud": "tab:blue", "image": "tab:orange"}


def recall_curve_figure(results: Mapping[str, RecallResult], title: str = "Average Recall@N") -> Figure:
    """Recall@1..25 per descriptor, one line each."""
    fig, ax = plt.subplots(figsize=(5, 3.5), dpi=100)
    for name, r in results.items():
        rec = list(r.recall_at_n)
        ax.plot(range(1, len(rec) + 1), rec, marker=".", label=f"{name} (AR@1 {r.ar1:.1f}, AR@1% {r.ar1p:.1f})", color=COLOURS.get(name))
    ax.set_xlabel("N (top-N retrieved)")
    ax.set_ylabel("recall [%]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
