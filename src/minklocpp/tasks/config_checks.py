"""Checks of a composed config that run before any work (no data read, no network built), each error
naming the full config key."""

from __future__ import annotations

import logging
import math
from typing import Any

from omegaconf import DictConfig, OmegaConf

from minklocpp.tasks.overrides import command_line_overrides, override_key

log = logging.getLogger(__name__)


class ConfigError(ValueError):
    """A config value that cannot work, named by its full key."""


_ABSENT = object()


def _get(cfg: DictConfig, key: str) -> Any:
    return OmegaConf.select(cfg, key, default=_ABSENT, throw_on_missing=False)


def _number(cfg: DictConfig, key: str, *, integer: bool = False, minimum: float | None = None, maximum: float | None = None,
            strict_min: bool = False, nullable: bool = False) -> float | int | None:
    """The value of ``key`` checked to be a number (an int if ``integer``) within bounds; absent keys pass."""
    v = _get(cfg, key)
    if v is _ABSENT or (v is None and nullable):
        return None
    kind = "an integer" if integer else "a number"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not float(v).is_integer()):
        raise ConfigError(f"{key} must be {kind}{' or null' if nullable else ''}, got {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(f"{key} must be finite, got {v}")
    if minimum is not None and (v <= minimum if strict_min else v < minimum):
        raise ConfigError(f"{key} must be {'>' if strict_min else '>='} {minimum:g}, got {v}")
    if maximum is not None and v > maximum:
        raise ConfigError(f"{key} must be <= {maximum:g}, got {v}")
    return v


def check_loader(cfg: DictConfig) -> None:
    """data.loader.* numbers (the data module names them data.<key>; here they get their full key)."""
    _number(cfg, "data.loader.batch_size", integer=True, minimum=4)
    _number(cfg, "data.loader.val_batch_size", integer=True, minimum=4)
    _number(cfg, "data.loader.eval_batch_size", integer=True, minimum=1)
    _number(cfg, "data.loader.quantization_step", minimum=0, strict_min=True)
    _number(cfg, "data.loader.max_points", integer=True, minimum=1, nullable=True)
    _number(cfg, "data.loader.num_points", integer=True, minimum=1, nullable=True)
    _number(cfg, "data.loader.num_workers", integer=True, minimum=0)
    _number(cfg, "data.loader.train_image_choices", integer=True, minimum=1)
    check_image_sizes(cfg)


# ResNet18 up to layer3 reduces an image by 16 in each direction
MIN_IMAGE_SIDE = 16
_IMAGE_SIZES = ("data.loader.train_image_transform.size", "data.loader.eval_image_transform.size")


def check_image_sizes(cfg: DictConfig) -> None:
    """The image sizes of the loader: null (the stored size) or [H, W], each side an integer of at least
    :data:`MIN_IMAGE_SIDE` when the model has an image branch."""
    if _get(cfg, "model.image") in (None, _ABSENT):
        return
    for key in _IMAGE_SIZES:
        size = _get(cfg, key)
        if size in (None, _ABSENT):
            continue
        if isinstance(size, (str, int, float)) or len(size) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in size):
            raise ConfigError(f"{key} must be null or [height, width] in pixels, got {size!r}")
        if min(size) < MIN_IMAGE_SIDE:
            raise ConfigError(f"{key}={list(size)}: each side must be >= {MIN_IMAGE_SIDE} pixels (the image branch reduces it 16-fold)")


def check_batch_sizes(cfg: DictConfig) -> None:
    """The dynamic batch size grows from data.loader.batch_size up to callbacks.batch_size.limit."""
    start = _number(cfg, "data.loader.batch_size", integer=True, minimum=4)
    limit = _number(cfg, "callbacks.batch_size.limit", integer=True, minimum=4, nullable=True)
    _number(cfg, "callbacks.batch_size.threshold", minimum=0, strict_min=True, maximum=1)
    _number(cfg, "callbacks.batch_size.rate", minimum=1, strict_min=True)
    if start is not None and limit is not None and limit < start:
        raise ConfigError(f"callbacks.batch_size.limit={limit} is below data.loader.batch_size={start}, the size training starts at; "
                          f"raise the limit or lower the batch size")


def _branches(cfg: DictConfig) -> dict[str, bool]:
    """Which descriptors the configured model gives: cloud / image branches, and fused with both."""
    cloud = _get(cfg, "model.cloud") not in (None, _ABSENT)
    image = _get(cfg, "model.image") not in (None, _ABSENT)
    return {"cloud": cloud, "image": image, "fused": cloud and image}


def check_loss(cfg: DictConfig) -> None:
    """loss.alpha / loss.beta / loss.margin, and that every head with weight > 0 has a descriptor."""
    alpha = _number(cfg, "loss.alpha", minimum=0, maximum=1)
    beta = _number(cfg, "loss.beta", minimum=0, maximum=1)
    _number(cfg, "loss.margin", minimum=0, strict_min=True)
    if alpha is None or beta is None:
        return
    if alpha + beta > 1 + 1e-9:
        raise ConfigError(f"loss.alpha + loss.beta must be <= 1 (the fused weight is 1 - alpha - beta), got {alpha} + {beta}")
    has = _branches(cfg)
    weights = {"fused": 1.0 - alpha - beta, "cloud": alpha, "image": beta}
    modality = _get(cfg, "modality.name")
    for head, w in weights.items():
        if w > 1e-12 and not has[head]:
            fix = {"cloud": "loss.alpha=1 loss.beta=0", "image": "loss.alpha=0 loss.beta=1"}.get(str(modality), "loss.alpha / loss.beta")
            raise ConfigError(
                f"loss.alpha={alpha:g}, loss.beta={beta:g} give the {head} head the weight {w:g}, but modality={modality} has no "
                f"{head} descriptor; for this modality set {fix}"
            )


# config groups (and a key of each) that only matter for one branch of the model
_BRANCH_GROUPS = {"cloud_pooling": "cloud", "cloud_backbone": "cloud", "cloud_block": "cloud", "sparse_backend": "cloud",
                  "image_pooling": "image", "fusion": "fused", "modality_dropout": "fused"}


def check_unused_choices(cfg: DictConfig, overrides: list[str]) -> None:
    """Refuse a command-line choice for a branch the modality does not use (``modality=image
    cloud_pooling=netvlad``): it would be silently ignored."""
    has = _branches(cfg)
    given = {override_key(o): o.split("=", 1)[1] if "=" in o else "" for o in overrides}
    modality = _get(cfg, "modality.name")
    for group, branch in _BRANCH_GROUPS.items():
        if group in given and not has[branch]:
            what = "fuses nothing (it has one branch)" if branch == "fused" else f"has no {branch} branch"
            raise ConfigError(f"{group}={given[group]} has no effect: the model of modality={modality} {what}; "
                              f"drop {group}=... or choose a modality that uses it")


# the top-level submodules of the network (minklocpp.models.minklocpp.MinkLocPP): what module.lr_overrides may name
LR_OVERRIDE_NAMES = ("cloud", "image", "fusion")


def check_lr_overrides(cfg: DictConfig) -> None:
    """``module.lr_overrides`` is a free-form map: a key that names no submodule of the network (a typo) would
    be ignored and that branch trained at ``optimizer.lr``, so it is refused, and every rate must be > 0."""
    rates = _get(cfg, "module.lr_overrides")
    if rates in (None, _ABSENT):
        return
    if not OmegaConf.is_dict(rates):
        raise ConfigError(f"module.lr_overrides must map submodule names ({', '.join(LR_OVERRIDE_NAMES)}) to "
                          f"learning rates, got {rates!r}")
    for name in rates:
        if name not in LR_OVERRIDE_NAMES:
            raise ConfigError(f"module.lr_overrides.{name}: unknown submodule; the network's are "
                              f"{', '.join(LR_OVERRIDE_NAMES)} (a misspelt name would train that branch at optimizer.lr)")
        _number(cfg, f"module.lr_overrides.{name}", minimum=0, strict_min=True)


def check_train_config(cfg: DictConfig, overrides: list[str] | None = None) -> None:
    """Every cross-field and type check of a training config, before any data is read."""
    check_loader(cfg)
    check_batch_sizes(cfg)
    check_loss(cfg)
    _number(cfg, "seed", integer=True)
    _number(cfg, "optimizer.lr", minimum=0, strict_min=True)
    _number(cfg, "trainer.max_epochs", integer=True, minimum=-1)
    check_lr_overrides(cfg)
    check_unused_choices(cfg, command_line_overrides() if overrides is None else overrides)


def check_eval_config(cfg: DictConfig) -> list[str]:
    """Checks of an evaluation config before the checkpoint or the data are read; returns the corruption
    names of ``eval.corruptions`` (``[all]`` expanded), each one checked against ``eval.available``."""
    check_loader(cfg)
    _number(cfg, "seed", integer=True)
    names = _get(cfg, "eval.corruptions")
    names = [] if names in (None, _ABSENT) else names
    if isinstance(names, str) or not OmegaConf.is_list(names) and not isinstance(names, list):
        raise ConfigError(f"eval.corruptions must be a list of names (e.g. [image_missing,point_dropout_50] or [all]), got {names!r}")
    names = [str(n) for n in names]
    available = list(_get(cfg, "eval.available") or [])
    if names == ["all"]:
        return available
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ConfigError(f"eval.corruptions: unknown {unknown}; available: {available} (or [all])")
    return names
