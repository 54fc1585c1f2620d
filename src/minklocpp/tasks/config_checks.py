"""Checks of a composed config that run before any work (no data read, no network built), each error
naming the full config key: the rules that span config groups (the loss heads against the model's
descriptors, the batch-size growth against its start, the image sizes against the image branch, a choice
for a branch the modality does not use), and the values of constructors the suite does not own (the
optimiser's rate, the trainer's epochs). A value of one object is checked by its own constructor, once
(:mod:`minklocpp.arguments`); :func:`check_arguments` builds the cheap ones at start, so their errors too
come before any work, named by the full key (:func:`minklocpp.tasks.instantiate.build`)."""

from __future__ import annotations

import logging
from typing import Any

from omegaconf import DictConfig, OmegaConf

from minklocpp.arguments import number
from minklocpp.losses.triplet import head_weights
from minklocpp.tasks.common import build_datamodule, build_loss
from minklocpp.tasks.instantiate import ConfigError
from minklocpp.tasks.overrides import command_line_overrides, override_key

log = logging.getLogger(__name__)

_ABSENT = object()


def _get(cfg: DictConfig, key: str) -> Any:
    return OmegaConf.select(cfg, key, default=_ABSENT, throw_on_missing=False)


def _number(cfg: DictConfig, key: str, **bounds: Any) -> float | int | None:
    """The value of ``key`` checked by :func:`minklocpp.arguments.number` (``bounds`` its keywords); absent keys
    pass."""
    v = _get(cfg, key)
    if v is _ABSENT:
        return None
    try:
        return number(key, v, **bounds)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _given_number(cfg: DictConfig, key: str) -> float | None:
    """The value of ``key`` if it is a number, else None (its own constructor names a bad one)."""
    v = _get(cfg, key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def check_arguments(cfg: DictConfig) -> None:
    """Build the loss and the data module (with its benchmark) once and drop them: their constructors check their
    own arguments (``loss.alpha``, ``data.loader.batch_size``, ``data.benchmark.positive_radius``, ...), and
    building them reads no data, so a bad value stops the command here, before any work, named by its full key."""
    build_loss(cfg)
    build_datamodule(cfg)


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
        if (
            isinstance(size, (str, int, float))
            or len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in size)
        ):
            raise ConfigError(f"{key} must be null or [height, width] in pixels, got {size!r}")
        if min(size) < MIN_IMAGE_SIDE:
            raise ConfigError(
                f"{key}={list(size)}: each side must be >= {MIN_IMAGE_SIDE} pixels (the image branch reduces it "
                "16-fold)"
            )


def check_batch_sizes(cfg: DictConfig) -> None:
    """The dynamic batch size grows from data.loader.batch_size up to callbacks.batch_size.limit."""
    start = _given_number(cfg, "data.loader.batch_size")
    limit = _number(cfg, "callbacks.batch_size.limit", integer=True, minimum=4, nullable=True)
    _number(cfg, "callbacks.batch_size.threshold", minimum=0, strict_min=True, maximum=1)
    _number(cfg, "callbacks.batch_size.rate", minimum=1, strict_min=True)
    if start is not None and limit is not None and limit < start:
        raise ConfigError(
            f"callbacks.batch_size.limit={limit} is below data.loader.batch_size={start:g}, the size "
            "training starts at; raise the limit or lower the batch size"
        )


def _branches(cfg: DictConfig) -> dict[str, bool]:
    """Which descriptors the configured model gives: cloud / image branches, and fused with both."""
    cloud = _get(cfg, "model.cloud") not in (None, _ABSENT)
    image = _get(cfg, "model.image") not in (None, _ABSENT)
    return {"cloud": cloud, "image": image, "fused": cloud and image}


def check_loss(cfg: DictConfig) -> None:
    """Every head that loss.alpha / loss.beta give a weight > 0 has a descriptor in the model (the weights
    themselves are the loss's own arguments)."""
    alpha, beta = _given_number(cfg, "loss.alpha"), _given_number(cfg, "loss.beta")
    if alpha is None or beta is None:
        return
    has = _branches(cfg)
    modality = _get(cfg, "modality.name")
    fixes = {"cloud": "loss.alpha=1 loss.beta=0", "image": "loss.alpha=0 loss.beta=1"}
    for head, w in head_weights(alpha, beta).items():
        if w > 1e-12 and not has[head]:
            raise ConfigError(
                f"loss.alpha={alpha:g}, loss.beta={beta:g} give the {head} head the weight {w:g}, but "
                f"modality={modality} has no {head} descriptor; for this modality set "
                f"{fixes.get(str(modality), 'loss.alpha / loss.beta')}"
            )


# config groups (and a key of each) that only matter for one branch of the model
_BRANCH_GROUPS = {
    "cloud_pooling": "cloud",
    "cloud_backbone": "cloud",
    "cloud_block": "cloud",
    "sparse_backend": "cloud",
    "image_pooling": "image",
    "fusion": "fused",
    "modality_dropout": "fused",
}


def check_unused_choices(cfg: DictConfig, overrides: list[str]) -> None:
    """Refuse a command-line choice for a branch the modality does not use (``modality=image
    cloud_pooling=netvlad``): it would be silently ignored."""
    has = _branches(cfg)
    given = {override_key(o): o.split("=", 1)[1] if "=" in o else "" for o in overrides}
    modality = _get(cfg, "modality.name")
    for group, branch in _BRANCH_GROUPS.items():
        if group in given and not has[branch]:
            what = "fuses nothing (it has one branch)" if branch == "fused" else f"has no {branch} branch"
            raise ConfigError(
                f"{group}={given[group]} has no effect: the model of modality={modality} {what}; "
                f"drop {group}=... or choose a modality that uses it"
            )


# the top-level submodules of the network (minklocpp.models.minklocpp.MinkLocPP): what module.lr_overrides may name
LR_OVERRIDE_NAMES = ("cloud", "image", "fusion")


def check_lr_overrides(cfg: DictConfig) -> None:
    """``module.lr_overrides`` is a free-form map: a key that names no submodule of the network (a typo) would
    be ignored and that branch trained at ``optimizer.lr``, so it is refused, and every rate must be > 0."""
    rates = _get(cfg, "module.lr_overrides")
    if rates in (None, _ABSENT):
        return
    if not OmegaConf.is_dict(rates):
        raise ConfigError(
            f"module.lr_overrides must map submodule names ({', '.join(LR_OVERRIDE_NAMES)}) to "
            f"learning rates, got {rates!r}"
        )
    for name in rates:
        if name not in LR_OVERRIDE_NAMES:
            raise ConfigError(
                f"module.lr_overrides.{name}: unknown submodule; the network's are "
                f"{', '.join(LR_OVERRIDE_NAMES)} (a misspelt name would train that branch at optimizer.lr)"
            )
        _number(cfg, f"module.lr_overrides.{name}", minimum=0, strict_min=True)


def check_train_config(cfg: DictConfig, overrides: list[str] | None = None) -> None:
    """Every check of a training config, before any data is read: the rules across groups, then the arguments
    of the loss and the data module (:func:`check_arguments`)."""
    check_image_sizes(cfg)
    check_batch_sizes(cfg)
    check_loss(cfg)
    _number(cfg, "seed", integer=True)
    _number(cfg, "optimizer.lr", minimum=0, strict_min=True)
    _number(cfg, "trainer.max_epochs", integer=True, minimum=-1)
    check_lr_overrides(cfg)
    check_unused_choices(cfg, command_line_overrides() if overrides is None else overrides)
    check_arguments(cfg)


def check_eval_config(cfg: DictConfig) -> list[str]:
    """Checks of an evaluation config before the checkpoint or the data are read; returns the corruption
    names of ``eval.corruptions`` (``[all]`` expanded), each one checked against ``eval.available``. The data
    module's own arguments are checked when it is built, after the checkpoint has set its input pipeline."""
    check_image_sizes(cfg)
    _number(cfg, "seed", integer=True)
    names = _get(cfg, "eval.corruptions")
    names = [] if names in (None, _ABSENT) else names
    if isinstance(names, str) or not OmegaConf.is_list(names) and not isinstance(names, list):
        raise ConfigError(
            f"eval.corruptions must be a list of names (e.g. [image_missing,point_dropout_50] or [all]), got {names!r}"
        )
    names = [str(n) for n in names]
    available = list(_get(cfg, "eval.available") or [])
    if names == ["all"]:
        return available
    unknown = [n for n in names if n not in available]
    if unknown:
        raise ConfigError(f"eval.corruptions: unknown {unknown}; available: {available} (or [all])")
    return names
