"""Geometric verification (``eval/verify=default``) in ``eval.py``: built from the config before anything is
embedded, then run on the descriptors of the evaluated set; its result goes to ``results.json`` under ``verify``.

    python src/eval.py ckpt_path=<run> eval/verify=default
    python src/eval.py ckpt_path=<run> data=kitti ... eval.loop_closure.enabled=true eval/verify=default
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from minklocpp.data.formats import read_cloud_bin
from minklocpp.evaluation.verification import VerificationProtocol, verification_table
from minklocpp.tasks.instantiate import build_option


def build_verification(cfg: DictConfig) -> VerificationProtocol | None:
    """The protocol ``eval.verify`` configures, or None when it is null (ValueError naming the key)."""
    return build_option(cfg, "eval.verify", VerificationProtocol, (ValueError, TypeError, OSError))


def run_verification(cfg: DictConfig, layout: Any, descriptors: dict, cloud_root: str | Path) -> dict | None:
    """The protocol on the evaluated set's descriptors (None when ``eval.verify`` is null); prints its table."""
    protocol = build_verification(cfg)
    if protocol is None:
        return None
    root = Path(cloud_root)
    result = protocol(layout, descriptors, lambda e: read_cloud_bin(root / layout.rel_path[e], num_points=None))
    print("\n" + verification_table(result))
    return result


def loop_closure_verifier(cfg: DictConfig, layout: Any, cloud_root: str | Path | None) -> dict:
    """The keyword arguments that add verification to ``evaluate_loop_closure`` (``verify``, ``verify_k``,
    ``distance_weight``, ``max_distance_ratio``), or {} when ``eval.verify`` is null or there are no clouds."""
    protocol = build_verification(cfg)
    if protocol is None or cloud_root is None:
        return {}
    root = Path(cloud_root)
    verify = protocol.pair_verifier(layout, lambda e: read_cloud_bin(root / layout.rel_path[e], num_points=None))
    return {
        "verify": verify,
        "verify_k": int(protocol.loop_closure_k),
        "distance_weight": protocol.distance_weight,
        "max_distance_ratio": protocol.max_distance_ratio,
    }
