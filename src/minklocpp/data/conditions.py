"""Traversals by condition: which run was driven in which condition, the poses of an evaluation set's
elements, and the split of an evaluation set into one reference database and one query split per condition
(the RobotCar Seasons evaluation of the paper's Tab. VII; the protocol is
:mod:`minklocpp.evaluation.conditions`).

Two sources name each run's condition (``labels()`` -> :class:`ConditionLabels`):

* :class:`GeneratedConditions`: the synthetic town's manifest (``synthetic.json``), which records the
  condition of every traversal and which one was sampled densely as the reference;
* :class:`RunConditions`: a mapping given in the config, for real data whose runs carry their condition only
  in their names (Oxford RobotCar: the date and time of the drive).

Two sources give each element's pose (``poses(layout)`` -> :class:`ElementPoses`):

* :class:`PoseFiles`: ``pointcloud_poses_20m.csv`` beside each run's locations (timestamp, northing, easting,
  heading), the true poses the generator writes with ``write_poses: true``;
* :class:`TrajectoryHeadings`: the positions of the evaluation set, the heading the direction of travel
  between the run's neighbouring submaps (real data has no heading in its pickles or CSVs).

Headings are radians, counter-clockwise from east (east 0, north pi / 2), as the generator's trajectories.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from minklocpp.data.formats import DataFormatError, read_csv_columns
from minklocpp.data.layout import EvalLayout
from minklocpp.io import atomic_write_bytes

POSES_CSV = "pointcloud_poses_20m.csv"
"""The true poses of a run's evaluation submaps, beside ``pointcloud_locations_20m.csv``."""
GENERATED_MANIFEST = "synthetic.json"  # minklocpp.data.synthetic.generator.MANIFEST (the generator imports this module)


# --------------------------------------------------------------------------- pose files


@dataclass(frozen=True)
class Poses:
    """Rows of a poses CSV: (N,) int64 timestamps (the ``.bin`` stems), (N,) float64 northing and easting
    (metres, UTM) and (N,) float64 heading (radians, counter-clockwise from east)."""

    timestamps: np.ndarray
    northing: np.ndarray
    easting: np.ndarray
    heading: np.ndarray


def write_poses_csv(path: str | os.PathLike, poses: Poses) -> None:
    """Write ``timestamp,northing,easting,heading_deg`` (degrees in the file, full float precision)."""
    buf = io.StringIO()
    buf.write("timestamp,northing,easting,heading_deg\n")
    for t, n, e, h in zip(poses.timestamps, poses.northing, poses.easting, poses.heading):
        buf.write(f"{int(t)},{float(n)!r},{float(e)!r},{math.degrees(float(h))!r}\n")
    atomic_write_bytes(path, buf.getvalue().encode(), fsync=False)


def read_poses_csv(path: str | os.PathLike) -> Poses:
    """Read ``timestamp,northing,easting,heading_deg`` rows (DataFormatError naming the file and line)."""
    cols, rows = read_csv_columns(path, ("timestamp", "northing", "easting", "heading_deg"))
    ts, n, e, h = [], [], [], []
    for line_no, row in rows:
        try:
            ts.append(int(row[cols[0]]))
            n.append(float(row[cols[1]]))
            e.append(float(row[cols[2]]))
            h.append(math.radians(float(row[cols[3]])))
        except (ValueError, IndexError):
            raise DataFormatError(f"{path}:{line_no}: cannot parse row {row}") from None
    arr = lambda v: np.asarray(v, dtype=np.float64)  # noqa: E731
    return Poses(np.asarray(ts, dtype=np.int64), arr(n), arr(e), arr(h))


def run_of(rel_path: str) -> str:
    """The run (traversal) of an element: the folder above its submap folder (``oxford/<run>/pointcloud_20m/<t>.bin``,
    as the authors' code tells it)."""
    return Path(rel_path).parent.parent.name


def timestamp_of(rel_path: str) -> int:
    """The timestamp of an element: its file stem (microseconds)."""
    try:
        return int(Path(rel_path).stem)
    except ValueError:
        raise DataFormatError(f"{rel_path}: the file name is not a timestamp") from None


# --------------------------------------------------------------------------- which run is which condition


@dataclass(frozen=True)
class ConditionLabels:
    """``conditions``: run name -> condition; ``reference``: the run whose database every query split searches."""

    conditions: dict[str, str]
    reference: str


@dataclass
class RunConditions:
    """The conditions of real runs, named in the config (Oxford runs carry theirs only in their names' dates).

    Args:
        runs: run name (the folder, e.g. ``2014-12-16-18-44-24``) -> condition (any name: ``night``, ``rain``...).
        reference: the run whose database is searched (RobotCar Seasons: its overcast reference traversal).
    """

    runs: Mapping[str, str]
    reference: str

    def __post_init__(self) -> None:
        if not isinstance(self.runs, Mapping) or not self.runs:
            raise ValueError(
                "eval.protocol.labels.runs must map run names to conditions, e.g. {2014-12-16-18-44-24: night}"
            )
        bad = [k for k, v in self.runs.items() if not isinstance(v, str) or not v]
        if bad:
            raise ValueError(f"eval.protocol.labels.runs: the condition of run {bad[0]} must be a non-empty name")
        self.runs = {str(k): str(v) for k, v in self.runs.items()}
        if not isinstance(self.reference, str) or not self.reference:
            raise ValueError("eval.protocol.labels.reference must name the run of the database")

    def labels(self) -> ConditionLabels:
        return ConditionLabels(dict(self.runs), self.reference)


@dataclass
class GeneratedConditions:
    """The conditions of the synthetic town's traversals, from its manifest ``<root>/synthetic.json``.

    Args:
        root: the generated dataset (``data.root``).
        reference: the run of the database; None: the traversal the generator sampled densely
            (``reference_spacing_m``, the seasons variant).
    """

    root: str
    reference: str | None = None

    def labels(self) -> ConditionLabels:
        path = Path(self.root) / GENERATED_MANIFEST
        try:
            runs = json.loads(path.read_text())["summary"]["runs"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise DataFormatError(
                f"{path}: not a complete synthetic dataset's manifest ({e}); run `python src/prepare.py` "
                "with the same data config first"
            ) from None
        conditions = {str(r["name"]): str(r["condition"]) for r in runs}
        reference = self.reference
        if reference is None:
            dense = [str(r["name"]) for r in runs if r.get("reference")]
            if not dense:
                raise ValueError(
                    f"{path}: no traversal of this dataset was sampled densely (its generator's "
                    "reference_spacing_m is null); use data=synthetic_seasons, or name the database run in "
                    f"eval.protocol.labels.reference (one of {sorted(conditions)})"
                )
            reference = dense[0]
        return ConditionLabels(conditions, reference)


# --------------------------------------------------------------------------- poses of the elements


@dataclass(frozen=True)
class ElementPoses:
    """Pose of every element of an evaluation set: ``position`` (N, 2) [northing, easting] metres, ``heading``
    (N,) radians counter-clockwise from east, and a line saying where they come from."""

    position: np.ndarray
    heading: np.ndarray
    source: str


@dataclass
class PoseFiles:
    """True poses from each run's poses CSV (written by the generator with ``write_poses: true``).

    Args:
        root: the folder the evaluation set's relative paths start from (``data.root``).
        csv: the file beside each run's locations CSV.
    """

    root: str
    csv: str = POSES_CSV

    def poses(self, layout: EvalLayout) -> ElementPoses:
        by_run: dict[Path, dict[int, int]] = {}
        tables: dict[Path, Poses] = {}
        pos = np.zeros((len(layout), 2))
        heading = np.zeros(len(layout))
        for i, rel in enumerate(layout.rel_path):
            path = Path(self.root) / Path(rel).parent.parent / self.csv
            if path not in tables:
                if not path.is_file():
                    raise DataFormatError(
                        f"{path}: no poses file (the generator writes it with write_poses: true); "
                        "for data without one use eval/protocol/poses=trajectory"
                    )
                tables[path] = read_poses_csv(path)
                by_run[path] = {int(t): j for j, t in enumerate(tables[path].timestamps)}
            j = by_run[path].get(timestamp_of(rel))
            if j is None:
                raise DataFormatError(f"{path}: no pose for timestamp {timestamp_of(rel)} ({rel})")
            p = tables[path]
            pos[i] = (p.northing[j], p.easting[j])
            heading[i] = p.heading[j]
        return ElementPoses(pos, heading, f"true poses ({self.csv})")


@dataclass
class TrajectoryHeadings:
    """Positions of the evaluation set (its pickles or locations); heading: the direction of travel, from the
    run's submaps nearest before and after along the run (in time) that lie at least ``min_step_m`` away.

    Args:
        min_step_m: the shortest displacement a heading is taken over (guards against standing still).
    """

    min_step_m: float = 1.0

    def __post_init__(self) -> None:
        if not float(self.min_step_m) > 0:
            raise ValueError(f"eval.protocol.poses.min_step_m must be > 0, got {self.min_step_m}")

    def poses(self, layout: EvalLayout) -> ElementPoses:
        heading = np.full(len(layout), np.nan)
        runs: dict[str, list[int]] = {}
        for i, rel in enumerate(layout.rel_path):
            runs.setdefault(run_of(rel), []).append(i)
        for run, ids in runs.items():
            ids_arr = np.asarray(ids)
            ts = np.asarray([timestamp_of(layout.rel_path[i]) for i in ids], dtype=np.int64)
            uniq, first, inverse = np.unique(ts, return_index=True, return_inverse=True)
            track = layout.position[ids_arr[first]]  # one position per submap, in time order
            step = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(track, axis=0), axis=1))]
            here = np.arange(len(uniq))
            before = np.searchsorted(step, step - self.min_step_m, side="right") - 1
            after = np.searchsorted(step, step + self.min_step_m, side="left")
            before = np.where(before < 0, here, before)
            after = np.where(after >= len(uniq), here, after)
            if np.any(before == after):
                raise ValueError(
                    f"eval.protocol.poses: run {run} moves less than {self.min_step_m:g} m around some of its "
                    "submaps (or has one submap): no heading from its trajectory"
                )
            d = track[after] - track[before]
            heading[ids_arr] = np.arctan2(d[:, 0], d[:, 1])[inverse]
        return ElementPoses(
            layout.position.copy(),
            heading,
            f"positions of the evaluation set, heading from the trajectory (submaps >= {self.min_step_m:g} m apart)",
        )


# --------------------------------------------------------------------------- the split by condition


@dataclass(frozen=True)
class ConditionSplit:
    """One evaluation set as the conditions protocol sees it.

    Attributes:
        reference: the run of the database; database: (M,) element ids of its database entries.
        queries: condition -> (Q_c,) element ids of the queries of that condition's runs (layout order);
            the conditions in the order their first run appears in the layout.
        runs: condition -> the runs of that split.
        unlabelled: runs of the evaluation set that no label names (not evaluated).
    """

    reference: str
    database: np.ndarray
    queries: dict[str, np.ndarray]
    runs: dict[str, tuple[str, ...]]
    unlabelled: tuple[str, ...] = field(default_factory=tuple)


def run_names(layout: EvalLayout) -> list[str]:
    """The name of each run of ``layout`` (from its elements' paths; ValueError if a run mixes names)."""
    names: list[set[str]] = [set() for _ in range(layout.num_runs)]
    for r, rel in zip(layout.run, layout.rel_path):
        names[int(r)].add(run_of(rel))
    out = []
    for r, n in enumerate(names):
        if len(n) > 1:
            raise ValueError(
                f"evaluation run {r} holds elements of several runs ({sorted(n)[:3]}); cannot tell its condition"
            )
        out.append(next(iter(n)) if n else f"<empty run {r}>")
    return out


def split_by_condition(layout: EvalLayout, labels: ConditionLabels) -> ConditionSplit:
    """The reference run's database and one query split per condition of the other labelled runs.

    A run labelled with the reference's own condition (a second overcast traversal) is a query split like any
    other; the reference run's own queries are never evaluated. Runs no label names are left out (listed in
    ``unlabelled``). ValueError naming the config key: a labelled run or the reference is not in the set, or
    the reference has no database entries.
    """
    names = run_names(layout)
    index = {n: r for r, n in enumerate(names)}
    unknown = sorted(set(labels.conditions) - set(index))
    if unknown:
        raise ValueError(
            f"eval.protocol.labels: runs {unknown[:5]} are not in the evaluation set; its runs are {names[:8]}"
            f"{'...' if len(names) > 8 else ''}"
        )
    if labels.reference not in index:
        raise ValueError(
            f"eval.protocol.labels.reference: run {labels.reference!r} is not in the evaluation set; its runs are "
            f"{names[:8]}{'...' if len(names) > 8 else ''}"
        )
    ref = index[labels.reference]
    database = layout.database_elements(ref)
    if len(database) == 0:
        raise ValueError(f"eval.protocol.labels.reference: run {labels.reference!r} has no database entries")
    queries: dict[str, list[np.ndarray]] = {}
    runs: dict[str, list[str]] = {}
    for r, name in enumerate(names):
        cond = labels.conditions.get(name)
        if r == ref or cond is None:
            continue
        queries.setdefault(cond, []).append(layout.query_elements(r))
        runs.setdefault(cond, []).append(name)
    unlabelled = tuple(n for r, n in enumerate(names) if r != ref and n not in labels.conditions)
    return ConditionSplit(
        labels.reference,
        database,
        {c: np.concatenate(q) for c, q in queries.items()},
        {c: tuple(v) for c, v in runs.items()},
        unlabelled,
    )
