"""Readers for the files people have: scans, pose files, scan and image timestamps.

Scans: :class:`ScanReader` reads KITTI-style ``.bin`` (raw little-endian values, ``bin_columns`` per
point: x, y, z[, intensity, ...]), ``.pcd`` (``DATA ascii``, ``binary`` and ``binary_compressed``),
``.ply`` (``ascii`` / ``binary_little_endian``) and ``.npy`` (an (N, >=3) numeric array, never a
pickle); every reader returns (N, 4) float32 x, y, z, intensity (0 where the file has none).

Pose files (one per run), each a class to name with ``_target_`` (``conf/data/poses/*.yaml``):
:class:`CsvPoses` (``timestamp,x,y[,z,yaw]`` with a header), :class:`TumPoses` (``t tx ty tz qx qy qz
qw``) and :class:`KittiPoses` (3x4 row-major per line, times from a ``times.txt``). Each returns a
:class:`Trajectory`: times in seconds, 4x4 poses (world <- pose frame) and planar [northing, easting].

Scan / image timestamps: :class:`StemTimestamps` (the file stem is a number of ``unit_s`` seconds) or
:class:`StemFrameIndex` (the stem is the row of the pose file, as KITTI numbers its scans).

Every error is a :class:`~minklocpp.data.formats.DataFormatError` whose message starts with the file.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from minklocpp.data.formats import DataFormatError, read_ply_xyz
from minklocpp.io import atomic_write_bytes

INTENSITY_FIELDS = ("intensity", "i", "reflectance", "remission", "scalar_intensity")


# --------------------------------------------------------------------------- PCD


def _lzf_decompress(data: bytes, expected: int) -> bytes:
    """LZF (liblzf) decompression, as PCL's ``binary_compressed`` uses it."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            run = ctrl + 1
            if i + run > n:
                raise ValueError("literal run past the end of the data")
            out += data[i : i + run]
            i += run
        else:  # back reference
            length = ctrl >> 5
            if length == 7:
                if i >= n:
                    raise ValueError("truncated back reference")
                length += data[i]
                i += 1
            if i >= n:
                raise ValueError("truncated back reference")
            ref = len(out) - ((ctrl & 0x1F) << 8) - data[i] - 1
            i += 1
            if ref < 0:
                raise ValueError("back reference before the start of the data")
            for _ in range(length + 2):  # byte by byte: the source may overlap the bytes being written
                out.append(out[ref])
                ref += 1
    if len(out) != expected:
        raise ValueError(f"decompressed to {len(out)} bytes, the header says {expected}")
    return bytes(out)


_PCD_TYPES = {
    ("F", 4): "<f4",
    ("F", 8): "<f8",
    ("I", 1): "i1",
    ("I", 2): "<i2",
    ("I", 4): "<i4",
    ("I", 8): "<i8",
    ("U", 1): "u1",
    ("U", 2): "<u2",
    ("U", 4): "<u4",
    ("U", 8): "<u8",
}


def read_pcd(path: str | os.PathLike) -> np.ndarray:
    """A PCL ``.pcd`` file (v0.7 header; ``DATA ascii``, ``binary`` or ``binary_compressed``).

    Returns:
        (N, 4) float32 x, y, z, intensity (the first of :data:`INTENSITY_FIELDS` present, else 0).
        Organised clouds are flattened; NaN points are kept (the cloud pipeline drops them).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise DataFormatError(f"{path}: cannot read ({e.strerror or e})") from e
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise DataFormatError(f"{path}: PCD header has no DATA line")
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            break
    try:
        fields = header["FIELDS"]
        sizes = [int(s) for s in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(c) for c in header.get("COUNT", ["1"] * len(fields))]
        points = (
            int(header["POINTS"][0])
            if "POINTS" in header
            else int(header["WIDTH"][0]) * int(header.get("HEIGHT", ["1"])[0])
        )
        kind = header["DATA"][0].lower()
    except (KeyError, IndexError, ValueError) as e:
        raise DataFormatError(f"{path}: PCD header is missing or has a malformed {e} line") from None
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise DataFormatError(f"{path}: PCD header FIELDS / SIZE / TYPE / COUNT have different lengths")
    if not {"x", "y", "z"} <= set(fields):
        raise DataFormatError(f"{path}: PCD has no x, y, z fields (FIELDS {' '.join(fields)})")
    try:
        dtypes = [np.dtype(_PCD_TYPES[(t.upper(), s)]) for t, s in zip(types, sizes)]
    except KeyError:
        raise DataFormatError(f"{path}: PCD TYPE/SIZE {list(zip(types, sizes))} has an unsupported pair") from None
    # one column per scalar value; repeated names (PCL's "_" padding fields) are numbered
    cols, seen = [], set()
    for j, (f, dt, c) in enumerate(zip(fields, dtypes, counts)):
        for k in range(c):
            name = f if c == 1 and f not in seen else f"{f}__{j}_{k}"
            seen.add(name)
            cols.append((name, dt))
    body = raw[pos:]
    if points < 0:
        raise DataFormatError(f"{path}: PCD header gives {points} points")
    if kind == "ascii":
        # every point is a line of the body: a header claiming more than that is refused before any allocation
        lines = body.count(b"\n") + (0 if body.endswith(b"\n") or not body else 1)
        if points > lines:
            raise DataFormatError(
                f"{path}: PCD header says {points} points (POINTS / WIDTH x HEIGHT), the ascii "
                f"body has only {lines} lines"
            )
    try:
        if kind == "ascii":
            table = (
                np.loadtxt(io.BytesIO(body), dtype=np.float64, ndmin=2, max_rows=points)
                if points
                else np.zeros((0, len(cols)))
            )
            if table.shape != (points, len(cols)):
                raise DataFormatError(
                    f"{path}: PCD ascii body has shape {table.shape}, the header says {points} x {len(cols)}"
                )
            arr = {n: table[:, j] for j, (n, _) in enumerate(cols)}
        elif kind == "binary":
            rec = np.dtype([(f"c{j}", dt) for j, (_, dt) in enumerate(cols)])
            if len(body) < points * rec.itemsize:
                raise DataFormatError(
                    f"{path}: PCD binary body has {len(body)} bytes, {points} points of {rec.itemsize} need "
                    f"{points * rec.itemsize}"
                )
            data = np.frombuffer(body, dtype=rec, count=points)
            arr = {n: data[f"c{j}"] for j, (n, _) in enumerate(cols)}
        elif kind == "binary_compressed":
            if len(body) < 8:
                raise DataFormatError(f"{path}: PCD binary_compressed body shorter than its 8-byte size header")
            csize, usize = np.frombuffer(body[:8], dtype="<u4")
            flat = _lzf_decompress(body[8 : 8 + int(csize)], int(usize))
            arr, off = {}, 0
            for n, dt in cols:  # column-major: all values of the first field, then the next
                arr[n] = np.frombuffer(flat, dtype=dt, count=points, offset=off)
                off += points * dt.itemsize
        else:
            raise DataFormatError(f"{path}: PCD DATA '{kind}' is not ascii, binary or binary_compressed")
    except ValueError as e:
        raise DataFormatError(f"{path}: cannot parse the PCD {kind} body ({e})") from e
    out = np.zeros((points, 4), dtype=np.float32)
    for j, f in enumerate(("x", "y", "z")):
        out[:, j] = arr[f]
    inten = next((f for f in INTENSITY_FIELDS if f in arr), None)
    if inten is not None:
        out[:, 3] = arr[inten]
    return out


def write_pcd(path: str | os.PathLike, points: np.ndarray, binary: bool = True) -> None:
    """Write (N, 3 | 4) float32 points as a PCD v0.7 file (x y z [intensity]), ``binary`` or ``ascii``."""
    pts = np.asarray(points, dtype=np.float32)
    fields = ["x", "y", "z", "intensity"][: pts.shape[1]]
    head = (
        f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {' '.join(fields)}\nSIZE "
        f"{' '.join(['4'] * len(fields))}\n"
        f"TYPE {' '.join(['F'] * len(fields))}\nCOUNT {' '.join(['1'] * len(fields))}\nWIDTH {len(pts)}\nHEIGHT 1\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {len(pts)}\nDATA {'binary' if binary else 'ascii'}\n"
    )
    body = (
        pts.astype("<f4").tobytes()
        if binary
        else "".join(" ".join(f"{v:.6g}" for v in row) + "\n" for row in pts).encode()
    )
    atomic_write_bytes(path, head.encode() + body, fsync=False)


# --------------------------------------------------------------------------- scans


def read_npy_cloud(path: str | os.PathLike) -> np.ndarray:
    """An ``.npy`` (N, >=3) numeric array (x, y, z[, intensity]); object arrays are refused (no pickle)."""
    path = Path(path)
    try:
        arr = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DataFormatError(f"{path}: cannot read as a numeric .npy array ({e})") from e
    if arr.dtype.names:  # a structured array: x, y, z fields
        if not {"x", "y", "z"} <= set(arr.dtype.names):
            raise DataFormatError(f"{path}: structured .npy array without x, y, z fields (has {arr.dtype.names})")
        inten = next((f for f in INTENSITY_FIELDS if f in arr.dtype.names), None)
        cols = [arr["x"], arr["y"], arr["z"], arr[inten] if inten else np.zeros(arr.shape[0])]
        return np.stack([np.asarray(c, dtype=np.float32).reshape(-1) for c in cols], axis=1)
    if arr.ndim != 2 or arr.shape[1] < 3 or not np.issubdtype(arr.dtype, np.number):
        raise DataFormatError(f"{path}: expected an (N, >=3) numeric array, got shape {arr.shape} {arr.dtype}")
    out = np.zeros((arr.shape[0], 4), dtype=np.float32)
    out[:, : min(4, arr.shape[1])] = arr[:, :4]
    return out


@dataclass
class ScanReader:
    """Reads one scan file by its suffix; which suffixes a run's scan folder may hold.

    Args:
        suffixes: file suffixes taken from the scan folder (others are ignored).
        bin_columns: values per point in a ``.bin`` (KITTI: 4 = x, y, z, reflectance).
        bin_dtype: numpy dtype of those values, little-endian (KITTI: float32).
    """

    suffixes: Sequence[str] = (".bin", ".pcd", ".ply", ".npy")
    bin_columns: int = 4
    bin_dtype: str = "float32"

    def __post_init__(self) -> None:
        self.suffixes = tuple(s if s.startswith(".") else f".{s}" for s in (str(x).lower() for x in self.suffixes))
        unknown = [s for s in self.suffixes if s not in (".bin", ".pcd", ".ply", ".npy")]
        if unknown:
            raise ValueError(
                f"data.benchmark.scans.suffixes: {unknown} not readable; the readers are .bin, .pcd, .ply, .npy"
            )
        if int(self.bin_columns) < 3:
            raise ValueError(f"data.benchmark.scans.bin_columns must be >= 3 (x, y, z), got {self.bin_columns}")

    def list(self, folder: Path) -> list[Path]:
        """The scan files of ``folder``, sorted by name (hidden files skipped)."""
        return sorted(
            p
            for p in folder.iterdir()
            if p.suffix.lower() in self.suffixes and not p.name.startswith(".") and p.is_file()
        )

    def read_bin(self, path: Path) -> np.ndarray:
        dt = np.dtype(self.bin_dtype).newbyteorder("<")
        try:
            raw = np.fromfile(path, dtype=dt)
        except OSError as e:
            raise DataFormatError(f"{path}: cannot read ({e.strerror or e})") from e
        c = int(self.bin_columns)
        if raw.size == 0 or raw.size % c:
            raise DataFormatError(
                f"{path}: {raw.size} {self.bin_dtype} values is not a non-empty multiple of {c} "
                f"(data.benchmark.scans.bin_columns)"
            )
        pts = raw.reshape(-1, c)
        out = np.zeros((pts.shape[0], 4), dtype=np.float32)
        out[:, : min(4, c)] = pts[:, :4]
        return out

    def __call__(self, path: str | os.PathLike) -> np.ndarray:
        """(N, 4) float32 x, y, z, intensity."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix == ".bin":
            return self.read_bin(path)
        if suffix == ".pcd":
            return read_pcd(path)
        if suffix == ".ply":
            try:
                return read_ply_xyz(path)
            except (OSError, KeyError, ValueError) as e:
                if isinstance(e, DataFormatError):
                    raise
                raise DataFormatError(f"{path}: cannot read PLY ({type(e).__name__}: {e})") from e
        if suffix == ".npy":
            return read_npy_cloud(path)
        raise DataFormatError(
            f"{path}: no reader for '{suffix}' (data.benchmark.scans.suffixes: {list(self.suffixes)})"
        )


# --------------------------------------------------------------------------- poses


@dataclass(frozen=True)
class Trajectory:
    """Poses of one run, in time order.

    Attributes:
        times: (N,) float64 seconds.
        poses: (N, 4, 4) float64, world <- pose frame.
        planar_axes: the two world axes that are [northing, easting] (the suite's position convention).
        source: the pose file.
    """

    times: np.ndarray
    poses: np.ndarray
    planar_axes: tuple[int, int]
    source: str

    @property
    def planar(self) -> np.ndarray:
        """(N, 2) float64 [northing, easting] in metres."""
        return self.poses[:, list(self.planar_axes), 3]

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def order_problems(self) -> list[str]:
        """One message per pose whose time is not after the previous one (the file's line order)."""
        bad = np.flatnonzero(np.diff(self.times) <= 0) + 1
        return [
            f"pose {int(i)} (t = {float(self.times[i])!r} s) is not after pose {int(i) - 1} (t = "
            f"{float(self.times[i - 1])!r} s)"
            for i in bad
        ]


def _rot_z(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.zeros((yaw.shape[0], 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions [qx, qy, qz, qw] (normalised here) -> (N, 3, 3) rotations."""
    q = np.asarray(q, dtype=np.float64)
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    if (norm < 1e-12).any():
        raise ValueError("a zero quaternion")
    x, y, z, w = (q / norm).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], axis=1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], axis=1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], axis=1),
        ],
        axis=1,
    )


def _homogeneous(rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    out = np.tile(np.eye(4), (rot.shape[0], 1, 1))
    out[:, :3, :3], out[:, :3, 3] = rot, trans
    return out


def _axes(planar: Sequence[int], path: Path) -> tuple[int, int]:
    axes = tuple(int(a) for a in planar)
    if len(axes) != 2 or len(set(axes)) != 2 or not all(0 <= a <= 2 for a in axes):
        raise ValueError(
            "data.benchmark.poses.planar: two different world axes in 0..2 for [northing, easting], got "
            f"{list(planar)} ({path})"
        )
    return axes  # type: ignore[return-value]


def _finite_rows(path: Path, table: np.ndarray, first_line: int = 1) -> None:
    bad = np.flatnonzero(~np.isfinite(table).all(axis=1))
    if bad.size:
        raise DataFormatError(f"{path}:{int(bad[0]) + first_line}: non-finite value ({bad.size} rows)")


# a pose beyond this is no place on (or near) Earth in any frame (ECEF radius 6.4e6 m): a unit or column mix-up
MAX_COORDINATE_M = 1.0e8
# times beyond this do not fit the prepared layout's int64 microsecond timestamps
MAX_TIME_S = 9.0e12


def _plausible_rows(
    path: Path,
    table: np.ndarray,
    lines: Sequence[int] | int,
    coords: Sequence[int],
    time_col: int | None = None,
    time_unit_s: float = 1.0,
) -> None:
    """Refuse a pose file whose positions (columns ``coords``, metres) or times (column ``time_col`` in units
    of ``time_unit_s``) are out of any plausible range, naming the first such line. ``lines``: the file line
    of each row, or the line of the first row (rows follow one per line)."""

    def line(i: int) -> int:
        return int(lines[i]) if not isinstance(lines, int) else int(lines) + i

    far = np.abs(table[:, list(coords)]) > MAX_COORDINATE_M
    if far.any():
        i = int(np.flatnonzero(far.any(axis=1))[0])
        value = float(table[i, list(coords)][far[i]][0])
        raise DataFormatError(
            f"{path}:{line(i)}: position {value:g} m is beyond +-{MAX_COORDINATE_M:g} m, no place "
            f"in any frame on Earth ({int(far.any(axis=1).sum())} rows; a unit or column mix-up?)"
        )
    if time_col is not None:
        late = np.abs(table[:, time_col] * float(time_unit_s)) > MAX_TIME_S
        if late.any():
            i = int(np.flatnonzero(late)[0])
            t = float(table[i, time_col])
            raise DataFormatError(
                f"{path}:{line(i)}: time {t:g} x {float(time_unit_s):g} s is beyond +-{MAX_TIME_S:g} s "
                f"({int(late.sum())} rows; data.benchmark.poses.time_unit_s?)"
            )


def _read_rows(path: Path, columns: int, what: str) -> tuple[np.ndarray, list[int]]:
    """Whitespace-separated floats (``#`` comments and blank lines skipped) -> (N, columns) and line numbers."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise DataFormatError(f"{path}: cannot read the pose file ({e})") from e
    rows, lines = [], []
    for no, line in enumerate(text.splitlines(), start=1):
        s = line.split("#", 1)[0].replace(",", " ").split()
        if not s:
            continue
        if len(s) != columns:
            raise DataFormatError(f"{path}:{no}: {len(s)} values, expected {columns} ({what})")
        try:
            rows.append([float(v) for v in s])
        except ValueError:
            raise DataFormatError(f"{path}:{no}: cannot parse {line.strip()!r} as {columns} numbers ({what})") from None
        lines.append(no)
    if not rows:
        raise DataFormatError(f"{path}: no poses ({what})")
    return np.asarray(rows, dtype=np.float64), lines


@dataclass
class CsvPoses:
    """A CSV with a header row: time, x, y and optionally z and yaw (rotation about z).

    Args:
        file: the pose file, relative to the run folder.
        timestamp, x, y, z, yaw: column names (``z`` / ``yaw`` may be absent from the file: 0).
        time_unit_s: seconds per unit of the timestamp column (1e-6 for microseconds).
        yaw_degrees: the yaw column is in degrees (else radians).
        planar: which world axes are [northing, easting] (x east, y north: [1, 0]).
    """

    file: str = "poses.csv"
    timestamp: str = "timestamp"
    x: str = "x"
    y: str = "y"
    z: str = "z"
    yaw: str = "yaw"
    time_unit_s: float = 1.0
    yaw_degrees: bool = False
    planar: Sequence[int] = (1, 0)

    def __call__(self, run_dir: str | os.PathLike) -> Trajectory:
        path = Path(run_dir) / self.file
        try:
            text = path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise DataFormatError(f"{path}: cannot read the pose file ({e})") from e
        rows = [r for r in csv.reader(io.StringIO(text)) if r and not r[0].lstrip().startswith("#")]
        if len(rows) < 2:
            raise DataFormatError(
                f"{path}: expected a header ({self.timestamp},{self.x},{self.y}[,{self.z},{self.yaw}]) and at least "
                "one row"
            )
        header = [h.strip() for h in rows[0]]
        missing = [c for c in (self.timestamp, self.x, self.y) if c not in header]
        if missing:
            raise DataFormatError(f"{path}: header {header} lacks the column(s) {missing} (data.benchmark.poses)")
        want = [self.timestamp, self.x, self.y, self.z, self.yaw]
        idx = [header.index(c) if c in header else None for c in want]
        table = np.zeros((len(rows) - 1, 5), dtype=np.float64)
        for r, row in enumerate(rows[1:]):
            try:
                table[r] = [float(row[i]) if i is not None else 0.0 for i in idx]
            except (ValueError, IndexError):
                raise DataFormatError(f"{path}:{r + 2}: cannot parse row {row}") from None
        _finite_rows(path, table, 2)
        _plausible_rows(path, table, 2, coords=(1, 2, 3), time_col=0, time_unit_s=float(self.time_unit_s))
        yaw = np.deg2rad(table[:, 4]) if self.yaw_degrees else table[:, 4]
        poses = _homogeneous(_rot_z(yaw), table[:, 1:4])
        return Trajectory(table[:, 0] * float(self.time_unit_s), poses, _axes(self.planar, path), str(path))


@dataclass
class TumPoses:
    """TUM RGB-D trajectory format: ``timestamp tx ty tz qx qy qz qw`` per line, ``#`` comments.

    Args:
        file: relative to the run folder. planar: world axes that are [northing, easting].
    """

    file: str = "poses.txt"
    time_unit_s: float = 1.0
    planar: Sequence[int] = (1, 0)

    def __call__(self, run_dir: str | os.PathLike) -> Trajectory:
        path = Path(run_dir) / self.file
        table, lines = _read_rows(path, 8, "TUM: timestamp tx ty tz qx qy qz qw")
        _finite_rows(path, table)
        _plausible_rows(path, table, lines, coords=(1, 2, 3), time_col=0, time_unit_s=float(self.time_unit_s))
        try:
            rot = quaternion_to_matrix(table[:, 4:8])
        except ValueError:
            bad = int(np.flatnonzero(np.linalg.norm(table[:, 4:8], axis=1) < 1e-12)[0])
            raise DataFormatError(f"{path}:{lines[bad]}: zero quaternion") from None
        poses = _homogeneous(rot, table[:, 1:4])
        return Trajectory(table[:, 0] * float(self.time_unit_s), poses, _axes(self.planar, path), str(path))


@dataclass
class KittiPoses:
    """KITTI odometry poses: a 3x4 row-major matrix per line (camera 0: x right, y down, z forward).

    Args:
        file: the poses, relative to the run folder.
        times_file: one time in seconds per line (KITTI ``times.txt``), relative to the run folder;
            null: pose ``i`` is at ``i * period_s``.
        planar: axes that are [northing, easting]: [2, 0] (z forward, x right), as ``data=kitti``.
    """

    file: str = "poses.txt"
    times_file: str | None = "times.txt"
    period_s: float = 0.1
    planar: Sequence[int] = (2, 0)

    def __call__(self, run_dir: str | os.PathLike) -> Trajectory:
        path = Path(run_dir) / self.file
        table, lines = _read_rows(path, 12, "KITTI: 3x4 row-major pose, 12 numbers")
        _finite_rows(path, table)
        _plausible_rows(path, table, lines, coords=(3, 7, 11))
        poses = np.tile(np.eye(4), (table.shape[0], 1, 1))
        poses[:, :3, :] = table.reshape(-1, 3, 4)
        if self.times_file:
            tpath = Path(run_dir) / self.times_file
            times, tlines = _read_rows(tpath, 1, "one time in seconds per line")
            _finite_rows(tpath, times)
            _plausible_rows(tpath, times, tlines, coords=(), time_col=0)
            if times.shape[0] != table.shape[0]:
                raise DataFormatError(
                    f"{tpath}: {times.shape[0]} times for the {table.shape[0]} poses of {path}; expected one per pose"
                )
            times = times[:, 0]
        else:
            times = np.arange(table.shape[0], dtype=np.float64) * float(self.period_s)
        return Trajectory(times, poses, _axes(self.planar, path), str(path))


# --------------------------------------------------------------------------- timestamps of files

_NUMBER = re.compile(r"[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)?")


@dataclass
class StemTimestamps:
    """A file's time is its stem (the name without suffix) read as a number of ``unit_s`` seconds:
    ``1400000000123456.bin`` with ``unit_s: 1e-6``. ``prefix`` is stripped first (``scan_``)."""

    unit_s: float = 1e-6
    prefix: str = ""

    def __call__(self, files: Sequence[Path], trajectory: Trajectory) -> np.ndarray:
        out = np.empty(len(files), dtype=np.float64)
        for i, f in enumerate(files):
            stem = f.stem[len(self.prefix) :] if self.prefix and f.stem.startswith(self.prefix) else f.stem
            if not _NUMBER.fullmatch(stem):
                raise DataFormatError(
                    f"{f}: the file name '{f.stem}' is not a timestamp (data.benchmark.*_times: StemTimestamps, "
                    f"prefix '{self.prefix}')"
                )
            # integers stay exact up to 2^63 through int(), then scaled
            out[i] = (int(stem) if stem.lstrip("+-").isdigit() else float(stem)) * float(self.unit_s)
        return out


@dataclass
class StemFrameIndex:
    """A file's stem is the row of the pose file (``000123.bin`` is pose 123); its time is that pose's."""

    prefix: str = ""

    def __call__(self, files: Sequence[Path], trajectory: Trajectory) -> np.ndarray:
        out = np.empty(len(files), dtype=np.float64)
        for i, f in enumerate(files):
            stem = f.stem[len(self.prefix) :] if self.prefix and f.stem.startswith(self.prefix) else f.stem
            if not stem.isdigit():
                raise DataFormatError(
                    f"{f}: the file name '{f.stem}' is not a frame number (data.benchmark.scan_times: StemFrameIndex)"
                )
            k = int(stem)
            out[i] = trajectory.times[k] if k < len(trajectory) else np.nan  # NaN: no pose (reported by the caller)
        return out


# --------------------------------------------------------------------------- pose interpolation


def interpolate_poses(
    trajectory: Trajectory, times: np.ndarray, max_gap_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses at ``times`` by linear interpolation between the two bracketing poses (rotation by the
    nearer of the two; translation linear), for trajectories in time order.

    Returns:
        poses (M, 4, 4), planar (M, 2), ok (M,) bool: False where a time lies outside the trajectory,
        is NaN, or the bracketing poses are more than ``max_gap_s`` apart (a scan without a pose).
    """
    t = trajectory.times
    times = np.asarray(times, dtype=np.float64)
    out = np.tile(np.eye(4), (times.shape[0], 1, 1))
    ok = np.isfinite(times) & (times >= t[0] - 1e-9) & (times <= t[-1] + 1e-9)
    hi = np.clip(np.searchsorted(t, np.where(ok, times, t[0]), side="left"), 0, len(t) - 1)
    lo = np.clip(hi - 1, 0, len(t) - 1)
    exact = np.abs(t[hi] - times) <= 1e-9
    lo = np.where(exact, hi, lo)
    gap = t[hi] - t[lo]
    ok &= gap <= max_gap_s
    w = np.where(gap > 0, (times - t[lo]) / np.where(gap > 0, gap, 1.0), 0.0)
    w = np.where(ok, np.clip(w, 0.0, 1.0), 0.0)
    P = trajectory.poses
    out[:, :3, 3] = (1 - w)[:, None] * P[lo, :3, 3] + w[:, None] * P[hi, :3, 3]
    near = np.where(w < 0.5, lo, hi)
    out[:, :3, :3] = P[near, :3, :3]
    return out, out[:, list(trajectory.planar_axes), 3], ok
