"""Building an optional config node of an evaluation option (``eval.verify``, ``eval.protocol``, ...)."""

from __future__ import annotations

from typing import TypeVar

import hydra
from hydra.errors import InstantiationException
from omegaconf import DictConfig, OmegaConf

T = TypeVar("T")


def build_option(cfg: DictConfig, key: str, expected: type[T],
                 errors: tuple[type[Exception], ...] = (ValueError, TypeError)) -> T | None:
    """The object the node ``key`` of ``cfg`` configures (``_target_``), or None when the node is null.

    Raises:
        ValueError prefixed with ``key``: a constructor's own ``errors`` (their messages name the argument), or an
            object that is not an ``expected``.
    """
    node = OmegaConf.select(cfg, key, default=None)
    if node is None:
        return None
    try:
        built = hydra.utils.instantiate(OmegaConf.to_container(node, resolve=True), _convert_="all")
    except InstantiationException as e:
        if isinstance(e.__cause__, errors):
            raise ValueError(f"{key}: {e.__cause__}") from None
        raise
    if not isinstance(built, expected):
        raise ValueError(f"{key}: expected a {expected.__name__}, got {type(built).__name__}")
    return built
