"""Search spaces for the Optuna sweeper that a flat parameter list cannot express."""

from __future__ import annotations

from omegaconf import DictConfig
from optuna.trial import Trial


def loss_weights(cfg: DictConfig, trial: Trial) -> None:
    """beta in [0, 1 - alpha], suggested after ``loss.alpha``, so that alpha + beta <= 1 always holds
    (the fused term's weight 1 - alpha - beta stays >= 0) and no trial is wasted on invalid weights."""
    alpha = float(trial.params["loss.alpha"])
    trial.suggest_float("loss.beta", 0.0, max(1.0 - alpha, 0.0))
