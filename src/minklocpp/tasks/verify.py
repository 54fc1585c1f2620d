"""Geometric verification (``eval/verify=default``) in ``eval.py``: built from the config before anything is
embedded, then run on the descriptors of the evaluated set; its result goes to ``results.json`` under ``verify``.

    python src/eval.py ckpt_path=<run> eval/verify=default
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import hydra
from hydra.errors import InstantiationException
from omegaconf import DictConfig, OmegaConf

from minklocpp.data.formats import read_cloud_bin
from minklocpp.evaluation.verification import VerificationProtocol, verification_table


def build_verification(cfg: DictConfig) -> VerificationProtocol | None:
    """The protocol ``eval.verify`` configures, or None when it is null (ValueError naming the key)."""
    node = OmegaConf.select(cfg, "eval.verify", default=None)
    if node is None:
        return None
    try:
        protocol = hydra.utils.instantiate(OmegaConf.to_container(node, resolve=True), _convert_="all")
    except InstantiationException as e:  # the constructors' messages name the key
        cause = e.__cause__
        if isinstance(cause, (ValueError, TypeError, OSError)):
            raise ValueError(f"eval.verify: {cause}") from None
        raise
    if not isinstance(protocol, VerificationProtocol):
        raise ValueError(f"eval.verify: expected a {VerificationProtocol.__name__}, got {type(protocol).__name__}")
    return protocol


def run_verification(cfg: DictConfig, layout: Any, descriptors: dict, cloud_root: str | Path) -> dict | None:
    """The protocol on the evaluated set's descriptors (None when ``eval.verify`` is null); prints its table."""
    protocol = build_verification(cfg)
    if protocol is None:
        return None
    root = Path(cloud_root)
    result = protocol(layout, descriptors, lambda e: read_cloud_bin(root / layout.rel_path[e], num_points=None))
    print("\n" + verification_table(result))
    return result
