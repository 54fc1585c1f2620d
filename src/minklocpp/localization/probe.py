"""Probe queries: what the model that built a place index answers for fixed inputs, recorded in the index,
so that an ONNX export is accepted for the index only if its graphs compute the same answers.

The fingerprint in an export's ``manifest.json`` is declared by that file, which nothing signs (an edited
manifest once let another model's export through, top-1 about 446 m off). The probe checks what the
graphs themselves compute: the index's ``meta["probe"]`` holds the eager network's descriptors of one
deterministic submap and image, fed through the index's query pipeline; the export must reproduce every
one of them within :data:`PROBE_TOLERANCE` in every graph the localiser or ``ExportedModel.describe`` may
run (the voxel graphs, the image graph, and the raw-point graphs where the export has them).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from minklocpp.models.export import surface_cloud

PROBE_VERSION = 1
PROBE_SEED = 7919
PROBE_POINTS = 2048
PROBE_IMAGE_HW = (48, 64)
# the export check holds ONNX within 1e-4 of the eager network; another model differs by O(1)
PROBE_TOLERANCE = 1e-3

# one probe per sensor combination the model answers: name -> (uses the cloud, uses the image)
COMBINATIONS = {"cloud+image": (True, True), "cloud": (True, False), "image": (False, True)}


def probe_inputs(max_points: int | None) -> tuple[np.ndarray, np.ndarray]:
    """((N, 3) float64 submap in [-1, 1], (H, W, 3) uint8 RGB image): the fixed probe inputs (N <= max_points,
    so the query pipeline keeps every point and a raw-point graph sees the same points)."""
    n = PROBE_POINTS if not max_points else min(PROBE_POINTS, int(max_points))
    cloud = surface_cloud(n, PROBE_SEED).astype(np.float64)
    image = np.random.default_rng(PROBE_SEED).integers(0, 256, (*PROBE_IMAGE_HW, 3), dtype=np.uint8)
    return cloud, image


def combinations(heads: set[str]) -> dict[str, tuple[bool, bool]]:
    """The probe combinations of a model with these descriptor names."""
    if "fused" in heads:
        return dict(COMBINATIONS)
    return {k: v for k, v in COMBINATIONS.items() if k in heads}


Describe = Callable[[np.ndarray | None, np.ndarray | None], dict[str, np.ndarray]]


def record_probe(describe: Describe, heads: set[str], max_points: int | None) -> dict:
    """``meta["probe"]`` of an index: ``describe(cloud, image)`` (the eager model through the query pipeline,
    name -> (D,) descriptor) on every combination. Raises ValueError naming the head if one is not finite."""
    cloud, image = probe_inputs(max_points)
    outputs = {}
    for combo, (use_cloud, use_image) in combinations(heads).items():
        got = describe(cloud if use_cloud else None, image if use_image else None)
        for head, v in got.items():
            if not np.isfinite(v).all():
                raise ValueError(
                    f"the model's '{head}' descriptor of the probe query ({combo}) is not finite (NaN or inf)"
                )
        outputs[combo] = {head: np.asarray(v, dtype=np.float32).tolist() for head, v in got.items()}
    return {"version": PROBE_VERSION, "seed": PROBE_SEED, "max_points": max_points, "outputs": outputs}


def probe_mismatch(recorded: dict, describers: dict[str, Describe]) -> str | None:
    """None if every describer reproduces the recorded probe; else what differs, naming the graph and head.

    ``describers``: label (e.g. ``"voxel graphs"``) -> ``describe(cloud, image)`` of the model checked."""
    if recorded.get("version") != PROBE_VERSION:
        return f"the index's probe is of version {recorded.get('version')}, this version checks {PROBE_VERSION}"
    cloud, image = probe_inputs(recorded.get("max_points"))
    for label, describe in describers.items():
        for combo, want in recorded["outputs"].items():
            use_cloud, use_image = COMBINATIONS[combo]
            got = describe(cloud if use_cloud else None, image if use_image else None)
            for head, ref in want.items():
                if head not in got:
                    return f"its {label} give no '{head}' descriptor for a {combo} query"
                g, r = np.asarray(got[head], dtype=np.float64), np.asarray(ref, dtype=np.float64)
                if g.shape != r.shape:
                    return (
                        f"its {label} give a {g.size}-d '{head}' descriptor for a {combo} query, "
                        f"the index's model {r.size}-d"
                    )
                if not np.isfinite(g).all():
                    return (
                        f"its {label} emit a non-finite '{head}' descriptor (NaN or inf) for the probe query ({combo})"
                    )
                diff = float(np.abs(g - r).max())
                if not diff <= PROBE_TOLERANCE * max(1.0, float(np.abs(r).max())):
                    return (
                        f"its {label} give a '{head}' descriptor {diff:.3g} away from the index's model on the probe "
                        f"query ({combo}; tolerance {PROBE_TOLERANCE:g} relative)"
                    )
    return None
