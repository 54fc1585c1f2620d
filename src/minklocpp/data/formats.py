"""Readers and writers for the on-disk formats of the PointNetVLAD / MinkLoc++ benchmark.

Everything here is byte-level I/O with explicit errors; no geometry, no thresholds.

Layout (PointNetVLAD "benchmark_datasets" plus MinkLoc++ images)::

    <root>/oxford/<run>/pointcloud_20m_10overlap/<timestamp>.bin   training submaps
    <root>/oxford/<run>/pointcloud_locations_20m_10overlap.csv
    <root>/oxford/<run>/pointcloud_20m/<timestamp>.bin             evaluation submaps
    <root>/oxford/<run>/pointcloud_locations_20m.csv
    <image_root>/<run>/<image_timestamp>.png                       RGB images
    <image_root>/lidar2image_ndx.pickle                            lidar ts -> closest image ts

``.bin`` files are raw little-endian float64, exactly ``num_points x 3`` values, no header.
CSV files have the header ``timestamp,northing,easting``.
"""

from __future__ import annotations

import csv
import io
import os
import pickle
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from minklocpp.io import ForbiddenPickleError, atomic_write_bytes, load_restricted_pickle


class DataFormatError(ValueError):
    """A file on disk does not have the expected format. The message names the file."""


class UnsafePickleError(DataFormatError):
    """A data pickle asks to build something other than plain data (it could run code); it was not
    loaded and nothing in it ran. The message names the file and the refused global."""


# --------------------------------------------------------------------------- clouds


def read_cloud_bin(path: str | os.PathLike, num_points: int | None = 4096, dtype: str = "float64") -> np.ndarray:
    """Read a PointNetVLAD submap.

    Returns:
        (num_points, 3) float64 array. ``num_points=None`` accepts any multiple of 3 values.
    """
    path = Path(path)
    try:
        raw = np.fromfile(path, dtype=np.dtype(dtype).newbyteorder("<"))
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read ({e.strerror or e})") from e
    if raw.size % 3 != 0:
        raise DataFormatError(f"{path}: {raw.size} {dtype} values is not a multiple of 3")
    pts = raw.reshape(-1, 3)
    if num_points is not None and pts.shape[0] != num_points:
        raise DataFormatError(
            f"{path}: holds {pts.shape[0]} points ({path.stat().st_size} bytes), expected {num_points} "
            f"({num_points * 3 * np.dtype(dtype).itemsize} bytes)"
        )
    return pts.astype(np.float64, copy=False)


def check_submap(points: np.ndarray, path: str | os.PathLike) -> np.ndarray:
    """``points`` (N, 3) if it is a usable submap in the PointNetVLAD frame (non-empty, finite, in
    [-1, 1]); else a DataFormatError naming ``path``."""
    if points.shape[0] == 0:
        raise DataFormatError(f"{path}: empty cloud")
    if not np.isfinite(points).all():
        raise DataFormatError(f"{path}: NaN or inf coordinates")
    if (m := np.abs(points).max()) > 1.0 + 1e-6:
        raise DataFormatError(
            f"{path}: coordinates outside [-1, 1] (max |x| = {m:.3f}); a submap is centred and scaled to mean radius "
            "0.5"
        )
    return points


def write_cloud_bin(path: str | os.PathLike, points: np.ndarray) -> None:
    """Write an (N, 3) cloud as raw little-endian float64 (the PointNetVLAD .bin format)."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{path}: expected an (N, 3) array, got shape {points.shape}")
    atomic_write_bytes(path, np.ascontiguousarray(points, dtype="<f8").tobytes(), fsync=False)


def read_kitti_bin(path: str | os.PathLike) -> np.ndarray:
    """Read a KITTI Velodyne scan: raw float32 ``N x 4`` (x, y, z, reflectance) -> (N, 4) float32."""
    path = Path(path)
    try:
        raw = np.fromfile(path, dtype="<f4")
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read ({e.strerror or e})") from e
    if raw.size == 0 or raw.size % 4 != 0:
        raise DataFormatError(f"{path}: {raw.size} float32 values is not a non-empty multiple of 4 (x, y, z, r)")
    return raw.reshape(-1, 4)


def write_kitti_bin(path: str | os.PathLike, points: np.ndarray) -> None:
    """Write an (N, 4) float32 KITTI Velodyne scan."""
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 4:
        raise ValueError(f"{path}: expected an (N, 4) array, got shape {points.shape}")
    atomic_write_bytes(path, np.ascontiguousarray(points, dtype="<f4").tobytes(), fsync=False)


def read_ply_xyz(path: str | os.PathLike) -> np.ndarray:
    """Read x, y, z (and intensity if present) from a binary little-endian or ASCII PLY file.

    Returns:
        (N, 4) float32: x, y, z and the first further scalar property (intensity), 0 if absent.
    """
    path = Path(path)
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise DataFormatError(f"{path}: not a PLY file (no 'ply' magic or 'end_header')")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    body = data[data.index(b"\n", end) + 1 :]
    fmt = next((h.split()[1] for h in header if h.startswith("format")), "")
    types = {
        "char": "i1",
        "uchar": "u1",
        "short": "<i2",
        "ushort": "<u2",
        "int": "<i4",
        "uint": "<u4",
        "float": "<f4",
        "double": "<f8",
        "float32": "<f4",
        "float64": "<f8",
        "int32": "<i4",
        "uint8": "u1",
        "int8": "i1",
        "uint16": "<u2",
        "int16": "<i2",
        "uint32": "<u4",
    }
    count, props, in_vertex = 0, [], False
    for h in header:
        parts = h.split()
        if parts[:2] == ["element", "vertex"]:
            count, in_vertex = int(parts[2]), True
        elif parts and parts[0] == "element":
            in_vertex = False
        elif in_vertex and parts and parts[0] == "property":
            if parts[1] == "list":
                raise DataFormatError(f"{path}: list properties in the vertex element are not supported")
            props.append((parts[2], types[parts[1]]))
    names = [p[0] for p in props]
    if not {"x", "y", "z"} <= set(names):
        raise DataFormatError(f"{path}: vertex element lacks x, y, z properties (has {names})")
    if fmt == "binary_little_endian":
        arr = np.frombuffer(body, dtype=np.dtype(props), count=count)
    elif fmt == "ascii":
        arr = np.loadtxt(io.BytesIO(body), max_rows=count, dtype=np.dtype([(n, "<f8") for n in names]), ndmin=1)
    else:
        raise DataFormatError(f"{path}: PLY format '{fmt}' is not supported (binary_little_endian or ascii)")
    extra = [n for n in names if n not in ("x", "y", "z")]
    out = np.zeros((count, 4), dtype=np.float32)
    for i, n in enumerate(("x", "y", "z")):
        out[:, i] = arr[n]
    if extra:
        out[:, 3] = arr[extra[0]]
    return out


# --------------------------------------------------------------------------- locations


@dataclass(frozen=True)
class Locations:
    """Rows of a ``pointcloud_locations_*.csv`` file.

    Attributes:
        timestamps: (N,) int64 microseconds, also the .bin file stem.
        northing, easting: (N,) float64 metres (UTM).
    """

    timestamps: np.ndarray
    northing: np.ndarray
    easting: np.ndarray

    @property
    def positions(self) -> np.ndarray:
        """(N, 2) float64 [northing, easting]."""
        return np.stack([self.northing, self.easting], axis=1)

    def __len__(self) -> int:
        return int(self.timestamps.shape[0])


def read_csv_columns(path: str | os.PathLike, keys: tuple[str, ...]) -> tuple[list[int], list[tuple[int, list[str]]]]:
    """(the column of each of ``keys``, the non-empty rows after the header with their line numbers) of a CSV file;
    DataFormatError naming the file when it cannot be read or its header lacks one of ``keys``."""
    path = Path(path)
    try:
        rows = list(csv.reader(io.StringIO(path.read_text())))
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read ({e.strerror or e})") from e
    header = [h.strip() for h in rows[0]] if rows else []
    if any(k not in header for k in keys):
        raise DataFormatError(f"{path}: header {header} lacks one of {', '.join(keys)}")
    return [header.index(k) for k in keys], [(n, row) for n, row in enumerate(rows[1:], start=2) if row]


def read_locations_csv(path: str | os.PathLike) -> Locations:
    """Read ``timestamp,northing,easting`` rows; extra columns are ignored."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read ({e.strerror or e})") from e
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        raise DataFormatError(f"{path}: empty file, expected a 'timestamp,northing,easting' header")
    header = [h.strip() for h in rows[0]]
    try:
        cols = [header.index(k) for k in ("timestamp", "northing", "easting")]
    except ValueError:
        raise DataFormatError(f"{path}: header {header} lacks one of timestamp, northing, easting") from None
    ts, n, e = [], [], []
    for line_no, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            ts.append(
                int(float(row[cols[0]])) if "." in row[cols[0]] or "e" in row[cols[0]].lower() else int(row[cols[0]])
            )
            n.append(float(row[cols[1]]))
            e.append(float(row[cols[2]]))
        except (ValueError, IndexError):
            raise DataFormatError(f"{path}:{line_no}: cannot parse row {row}") from None
    return Locations(np.asarray(ts, dtype=np.int64), np.asarray(n, dtype=np.float64), np.asarray(e, dtype=np.float64))


def write_locations_csv(path: str | os.PathLike, locations: Locations) -> None:
    """Write ``timestamp,northing,easting`` with full float precision."""
    buf = io.StringIO()
    buf.write("timestamp,northing,easting\n")
    for t, n, e in zip(locations.timestamps, locations.northing, locations.easting):
        buf.write(f"{int(t)},{float(n)!r},{float(e)!r}\n")
    atomic_write_bytes(path, buf.getvalue().encode(), fsync=False)


# --------------------------------------------------------------------------- images


def read_image(path: str | os.PathLike, expected_size: tuple[int, int] | None = None) -> np.ndarray:
    """Read an RGB image.

    Args:
        expected_size: (height, width) to check, or None.

    Returns:
        (H, W, 3) uint8.
    """
    path = Path(path)
    try:
        with Image.open(path) as im:
            mode = im.mode
            if mode != "RGB":
                raise DataFormatError(f"{path}: image mode is {mode}, expected RGB (3 channels)")
            arr = np.array(im, dtype=np.uint8)
    except DataFormatError:
        raise
    except (OSError, SyntaxError, ValueError) as e:
        raise DataFormatError(f"{path}: cannot read image ({e})") from e
    if expected_size is not None and arr.shape[:2] != tuple(expected_size):
        raise DataFormatError(
            f"{path}: image is {arr.shape[0]}x{arr.shape[1]} (HxW), expected {expected_size[0]}x{expected_size[1]}"
        )
    return arr


def write_image(path: str | os.PathLike, image: np.ndarray) -> None:
    """Write an (H, W, 3) uint8 image as PNG."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"{path}: expected (H, W, 3) uint8, got {image.shape} {image.dtype}")
    buf = io.BytesIO()
    Image.fromarray(image, mode="RGB").save(buf, format="PNG", compress_level=1)
    atomic_write_bytes(path, buf.getvalue(), fsync=False)


# --------------------------------------------------------------------------- pickles


def write_pickle(path: str | os.PathLike, obj: object) -> None:
    """Pickle ``obj`` atomically (protocol 4, readable by Python >= 3.4)."""
    atomic_write_bytes(path, pickle.dumps(obj, protocol=4))


def read_pickle(path: str | os.PathLike, classes: Mapping[tuple[str, str], type] | None = None) -> object:
    """Load a data pickle through the restricted unpickler (:mod:`minklocpp.io`): plain data, numpy
    arrays and the given ``classes`` only. Every pickle the suite reads from a dataset comes here.

    Raises:
        UnsafePickleError: the file asks for any other global (nothing of it ran).
        DataFormatError: missing, truncated or otherwise unreadable; the message names the file.
    """
    path = Path(path)
    try:
        return load_restricted_pickle(path, classes)
    except FileNotFoundError:
        raise DataFormatError(f"{path}: file not found") from None
    except ForbiddenPickleError as e:
        raise UnsafePickleError(f"{path}: {e}") from None
    except (
        OSError,
        pickle.UnpicklingError,
        EOFError,
        AttributeError,
        ImportError,
        IndexError,
        TypeError,
        ValueError,
        KeyError,
    ) as e:
        raise DataFormatError(f"{path}: cannot unpickle ({type(e).__name__}: {e})") from e


def read_lidar2image_index(path: str | os.PathLike) -> dict[int, list[int]]:
    """Read ``lidar2image_ndx.pickle``: lidar timestamp -> image timestamps ordered by |dt|."""
    path = Path(path)
    ndx = read_pickle(path)
    if not isinstance(ndx, dict):
        raise DataFormatError(f"{path}: expected a dict lidar_ts -> [image_ts], got {type(ndx).__name__}")
    out: dict[int, list[int]] = {}
    for k, v in ndx.items():
        try:
            out[int(k)] = [int(t) for t in v]
        except (TypeError, ValueError):
            raise DataFormatError(
                f"{path}: entry {k!r} is not lidar_ts -> [image_ts, ...] (got {type(v).__name__})"
            ) from None
    return out
