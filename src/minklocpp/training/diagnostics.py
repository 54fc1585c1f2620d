"""Dominating-modality diagnostics (the paper's Sec. III-B and Table III, automated).

The paper's criterion: with batch-hard mining, the fraction of active triplets (non-zero loss)
of a unimodal descriptor measures how well it separates places. The modality that overfits more
has relatively *fewer* active triplets on training data and *more* on validation data than the
other; its overfitting gap (validation minus training active fraction) is the larger one. That
modality dominates the fused descriptor, and the remedy is to raise the loss weight of the other
modality (alpha for the cloud term, beta for the image term).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, field
from pathlib import Path

import lightning as L

from minklocpp.heads import BRANCHES
from minklocpp.run_dir import RunDir
from minklocpp.training.stats import HeadEpochSummary

log = logging.getLogger(__name__)

MODALITIES = BRANCHES
LOSS_WEIGHT = {"cloud": "loss.alpha", "image": "loss.beta"}


@dataclass
class Verdict:
    """The diagnosis of one epoch.

    Attributes:
        train, val: active-triplet fraction per modality head.
        gap: val - train per modality (the overfitting gap).
        dominating: the modality with the larger gap if it exceeds the other by ``tolerance``, else None.
        raise_weight: the loss weight to raise (of the other modality), or None.
        message: one line for people.
    """

    train: dict[str, float]
    val: dict[str, float]
    gap: dict[str, float]
    dominating: str | None
    raise_weight: str | None
    message: str


def diagnose(train: dict[str, float], val: dict[str, float], tolerance: float = 0.05) -> Verdict:
    """Name the dominating modality from active-triplet fractions per head (any head names).

    Args:
        train, val: head -> active-triplet fraction in [0, 1]; heads other than the unimodal ones
            (e.g. ``fused``) are ignored.
        tolerance: minimum difference of the two gaps to call one modality dominating.
    """
    heads = [m for m in MODALITIES if m in train and m in val]
    gap = {m: float(val[m] - train[m]) for m in heads}
    if len(heads) < 2:
        return Verdict(
            {m: train[m] for m in heads},
            {m: val[m] for m in heads},
            gap,
            None,
            None,
            "single-modality model: no dominating-modality diagnosis",
        )
    ranked = sorted(heads, key=lambda m: gap[m], reverse=True)
    top, other = ranked[0], ranked[1]
    if gap[top] - gap[other] < tolerance:
        msg = (
            "no dominating modality: overfitting gaps (val - train active triplets) "
            + ", ".join(f"{m} {gap[m]:+.3f}" for m in heads)
            + f" differ by less than {tolerance}"
        )
        return Verdict({m: train[m] for m in heads}, {m: val[m] for m in heads}, gap, None, None, msg)
    msg = (
        f"{top} dominates: it overfits more (active triplets train {train[top]:.3f} -> val {val[top]:.3f}, "
        f"gap {gap[top]:+.3f}; {other}: {train[other]:.3f} -> {val[other]:.3f}, gap {gap[other]:+.3f}); "
        f"raise {LOSS_WEIGHT[other]} (the {other} loss term)"
    )
    return Verdict({m: train[m] for m in heads}, {m: val[m] for m in heads}, gap, top, LOSS_WEIGHT[other], msg)


def _fractions(summary: dict) -> dict[str, float]:
    """Active fraction per head that mined any triplet (a split without negatives gives none)."""
    return {k: v.active_fraction for k, v in summary.items() if isinstance(v, HeadEpochSummary) and v.triplets > 0}


def _counts(summary: dict) -> dict[str, float]:
    return {k: v.active for k, v in summary.items() if isinstance(v, HeadEpochSummary) and v.triplets > 0}


@dataclass
class _History:
    epochs: list[dict] = field(default_factory=list)


class DominatingModalityDiagnostics(L.Callback):
    """Per epoch: active-triplet fractions per modality on train and validation, their gap and a
    verdict, as TensorBoard scalars (``diagnostics/…``) and text; at the end of training the final
    verdict is printed and written with the history to ``<output_dir>/diagnostics.json``.

    Args:
        output_dir: the run directory.
        tolerance: see :func:`diagnose`.
    """

    def __init__(self, output_dir: str, tolerance: float = 0.05) -> None:
        self.output_dir = Path(output_dir)
        self.tolerance = float(tolerance)
        self.history = _History()

    def state_dict(self) -> dict:
        return {"epochs": self.history.epochs}

    def load_state_dict(self, state: dict) -> None:
        self.history.epochs = list(state.get("epochs", []))

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or not hasattr(pl_module, "finalize_epoch"):
            return
        train, val = pl_module.finalize_epoch("train"), pl_module.finalize_epoch("val")
        tf, vf = _fractions(train), _fractions(val)
        if not tf or not vf:
            return
        verdict = diagnose(tf, vf, self.tolerance)
        row = {
            "epoch": trainer.current_epoch,
            "train_active_fraction": tf,
            "val_active_fraction": vf,
            "train_active_triplets": _counts(train),
            "val_active_triplets": _counts(val),
            "gap": verdict.gap,
            "dominating": verdict.dominating,
        }
        self.history.epochs = [r for r in self.history.epochs if r["epoch"] != trainer.current_epoch] + [row]
        if trainer.is_global_zero and trainer.logger is not None:
            metrics = {f"diagnostics/gap_{m}": g for m, g in verdict.gap.items()}
            if len(verdict.gap) == 2:
                metrics["diagnostics/gap_image_minus_cloud"] = verdict.gap["image"] - verdict.gap["cloud"]
            trainer.logger.log_metrics(metrics, step=trainer.current_epoch)
            exp = getattr(trainer.logger, "experiment", None)
            if hasattr(exp, "add_text"):
                exp.add_text("diagnostics/verdict", verdict.message, global_step=trainer.current_epoch)

    def final(self) -> dict | None:
        """The diagnosis at the end of training (last validated epoch) with the full history."""
        if not self.history.epochs:
            return None
        last = self.history.epochs[-1]
        verdict = diagnose(last["train_active_fraction"], last["val_active_fraction"], self.tolerance)
        return {
            "final": {
                "epoch": last["epoch"],
                **asdict(verdict),
                "train_active_triplets": last["train_active_triplets"],
                "val_active_triplets": last["val_active_triplets"],
            },
            "tolerance": self.tolerance,
            "epochs": self.history.epochs,
        }

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        doc = self.final()
        if doc is None or not trainer.is_global_zero:
            return
        RunDir(self.output_dir).write_diagnostics(doc)
        print(f"\nDominating-modality diagnosis (epoch {doc['final']['epoch']}): {doc['final']['message']}")
