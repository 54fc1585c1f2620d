"""Quantisers of the input pipeline other than the default cube of ``data.loader.quantization_step``
(a fraction of the [-1, 1] submap frame): voxel sizes in metres, and polar / cylindrical cells for
360-degree sensors, whose point density falls with range (fine cells near the sensor, coarse far off).

Both need submaps stored on a fixed metric scale: ``data=custom`` with ``data.benchmark.pipeline.scale_m``
set (points divided by ``scale_m`` metres, the sensor at the origin), the same ``scale_m`` given here.

    data.loader.quantizer={_target_: minklocpp.data.quantize.CylindricalQuantizer, \
        scale_m: 50, radial_m: 0.5, angular_deg: 1.0, height_m: 0.25}

A quantiser is named in checkpoints and place indexes by its class path and plain parameters;
:func:`quantizer_from_spec` builds only the classes of this module from such a spec (nothing else runs).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from minklocpp.data.preprocess import row_keys


def _unique_rows(cells: np.ndarray) -> np.ndarray:
    """(V, 3) int32 unique rows, sorted (as ``quantize``)."""
    if cells.shape[0] == 0:
        return np.zeros((0, 3), dtype=np.int32)
    keys = row_keys(cells)
    if keys is None:
        return np.unique(cells, axis=0).astype(np.int32)
    _, first = np.unique(keys, return_index=True)
    return cells[first].astype(np.int32)


@dataclass(frozen=True)
class MetricVoxelQuantizer:
    """Cubic voxels of ``voxel_m`` metres on submaps stored as metres / ``scale_m``."""

    voxel_m: float = 0.2
    scale_m: float = 50.0

    def __post_init__(self) -> None:
        if not (float(self.voxel_m) > 0 and float(self.scale_m) > 0):
            raise ValueError(
                f"data.loader.quantizer: voxel_m and scale_m must be > 0, got {self.voxel_m}, {self.scale_m}"
            )

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) stored points -> (V, 3) int32 unique voxel coordinates."""
        return _unique_rows(
            np.floor(np.asarray(points, dtype=np.float64) * (float(self.scale_m) / float(self.voxel_m))).astype(
                np.int64
            )
        )


@dataclass(frozen=True)
class CylindricalQuantizer:
    """Cylindrical cells (range ``radial_m`` metres, azimuth ``angular_deg`` degrees, height
    ``height_m`` metres) around the sensor at the origin, on submaps stored as metres / ``scale_m``.
    The azimuth index runs 0 .. 360 / angular_deg - 1 from -180 degrees; the convolution sees it as a
    grid axis (no wrap-around at +-180 degrees)."""

    radial_m: float = 0.5
    angular_deg: float = 1.0
    height_m: float = 0.25
    scale_m: float = 50.0

    def __post_init__(self) -> None:
        for k in ("radial_m", "angular_deg", "height_m", "scale_m"):
            if not float(getattr(self, k)) > 0:
                raise ValueError(f"data.loader.quantizer.{k} must be > 0, got {getattr(self, k)}")

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) stored points -> (V, 3) int32 unique (range, azimuth, height) cells."""
        p = np.asarray(points, dtype=np.float64) * float(self.scale_m)
        rho = np.hypot(p[:, 0], p[:, 1])
        phi = np.arctan2(p[:, 1], p[:, 0]) + np.pi  # [0, 2 pi]
        n_phi = int(np.ceil(360.0 / float(self.angular_deg)))
        cells = np.stack(
            [
                np.floor(rho / float(self.radial_m)),
                np.minimum(np.floor(np.rad2deg(phi) / float(self.angular_deg)), n_phi - 1),
                np.floor(p[:, 2] / float(self.height_m)),
            ],
            axis=1,
        ).astype(np.int64)
        return _unique_rows(cells)


QUANTIZERS: dict[str, type] = {f"{__name__}.{c.__name__}": c for c in (MetricVoxelQuantizer, CylindricalQuantizer)}


def spec_of(quantizer: Any) -> dict | None:
    """The plain spec (``_target_`` and parameters) of a quantiser of this module, or None."""
    if quantizer is None:
        return None
    target = f"{type(quantizer).__module__}.{type(quantizer).__name__}"
    if target not in QUANTIZERS:
        raise ValueError(f"data.loader.quantizer: {target} is not one of {sorted(QUANTIZERS)}")
    return {"_target_": target, **{f.name: float(getattr(quantizer, f.name)) for f in dataclasses.fields(quantizer)}}


def quantizer_from_spec(spec: Any) -> Any:
    """A quantiser from a spec (a dict with ``_target_`` as :func:`spec_of` writes it), an already
    built quantiser, or None. Only the classes of this module are built; anything else is refused."""
    if spec is None or callable(spec):
        return spec
    d = {str(k): v for k, v in dict(spec).items()}
    target = d.pop("_target_", None)
    if target not in QUANTIZERS:
        raise ValueError(
            f"quantizer: '{target}' is not one of {sorted(QUANTIZERS)} (a checkpoint or index may name only these)"
        )
    cls = QUANTIZERS[target]
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise ValueError(f"quantizer {target}: unknown parameters {sorted(unknown)}; it takes {sorted(names)}")
    return cls(**{k: float(v) for k, v in d.items()})
