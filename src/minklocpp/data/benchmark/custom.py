"""The ``data=custom`` kind: a folder of scans, a pose file and optional images -> the prepared layout
(the readers, submaps, splits and staging it uses: :mod:`minklocpp.data.custom`).

Raw layout (only ever read)::

    <root>/<run>/<scan_dir>/<stem>.{bin,pcd,ply,npy}   scans (the stem gives the time or the pose row)
    <root>/<run>/<pose file>                           CSV / TUM / KITTI poses (data/poses=csv|tum|kitti)
    <root>/<run>/<images.folder>/<stem>.{png,jpg}      optional camera frames (the stem gives the time)

``<root>`` may itself be the one run (it holds ``<scan_dir>``); else every sub-folder holding
``<scan_dir>`` is a run. Prepared layout (in ``prepared_dir``, the PointNetVLAD layout the data module
reads; stems are microseconds)::

    custom/<run>/submaps/<timestamp_us>.bin            float64 P x 3 in [-1, 1]
    custom/<run>/pointcloud_metric_20m.csv             each submap's pose and way back to metres (data.metric)
    images/<run>/<image_timestamp_us><suffix>          the images the index uses, copied byte for byte
    lidar2image_ndx.pickle                             submap timestamp -> image timestamps by |dt|
    training_queries.pickle, val_queries.pickle        training / validation tuples
    custom_evaluation_{database,query}.pickle          the test set
    custom_val_evaluation_{database,query}.pickle      the validation set
    custom_trajectory_evaluation_{...}.pickle          every submap of the evaluation runs (loop closure)
    minklocpp_prepared.json                            the manifest, written last (with a SHA-256 of every source
                                                       scan, pose file and image: a changed source is re-prepared)

Every check (poses in time order, a pose for every scan, an image for every submap, the areas,
tuples and sets) passes before anything is written; the submaps are built in a staging folder and
moved into place only once every scan made one; each file is written atomically, the manifest last.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import pickle
import shutil
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
from tqdm import tqdm

from minklocpp.arguments import number
from minklocpp.data.benchmark.base import (
    CUSTOM_MANIFEST_FORMAT,
    LIDAR2IMAGE,
    MANIFEST,
    EvalSetFiles,
    PreparedFiles,
    check_regions,
    read_manifest,
    warn_reprepare,
)
from minklocpp.data.benchmark.pnv import nearest_in_time
from minklocpp.data.custom.readers import ScanReader, StemFrameIndex, StemTimestamps, Trajectory, interpolate_poses
from minklocpp.data.custom.splits import RunElements, TimeSplit, densest_square, in_squares
from minklocpp.data.custom.staging import STAGING_MARKER, STAGING_PREFIX, clean_staging
from minklocpp.data.custom.submaps import CloudPipeline, SingleScan
from minklocpp.data.formats import DataFormatError, write_cloud_bin
from minklocpp.data.metric import METRIC_CSV, MetricTable, sensor_rows, write_metric_csv
from minklocpp.data.sources import changed_sources, record_sources, relative_name
from minklocpp.data.tuples import build_training_tuples
from minklocpp.io import atomic_write_bytes, atomic_write_json, process_identity

log = logging.getLogger(__name__)

LOCATION = "custom"
#: a submap whose sensor z axis leans further than this from the map's up is named in the log: a metric row keeps
#: position and heading only, so registration sees its roll and pitch as part of the scene
MAX_TILT_DEG = 10.0


@dataclass
class ImageSource:
    """Camera frames of each run.

    Args:
        folder: relative to the run folder.
        times: how a frame's file name gives its time (``StemTimestamps`` | ``StemFrameIndex``); None:
            as the scans' (``data.benchmark.scan_times``).
        suffixes: image files taken (all of one run's must share one suffix).
        max_dt_s: a submap whose closest frame is further than this in time has no image (an error).
        num_images: frames listed per submap in the lidar->image index, closest first (training draws
            among them within ``data.loader.train_image_window_s``).
    """

    folder: str = "images"
    times: Any = None
    suffixes: tuple = (".png", ".jpg", ".jpeg")
    max_dt_s: float = 0.1
    num_images: int = 20

    def __post_init__(self) -> None:
        self.suffixes = tuple(str(s).lower() if str(s).startswith(".") else f".{str(s).lower()}" for s in self.suffixes)
        self.max_dt_s = number("max_dt_s", self.max_dt_s, minimum=0, strict_min=True)
        self.num_images = number("num_images", self.num_images, integer=True, minimum=1)


@dataclass
class RunSurvey:
    """One run as read from disk: its scans with times and poses (only those with a pose)."""

    name: str
    folder: Path
    trajectory: Trajectory | None
    files: list[Path]
    times: np.ndarray
    poses: np.ndarray
    planar: np.ndarray
    image_files: list[Path] = field(default_factory=list)
    image_times: np.ndarray = field(default_factory=lambda: np.zeros(0))


Problems = Callable[[str, str], None]


def _raise(where: str, message: str) -> None:
    raise DataFormatError(f"{where}: {message}")


def _us(t: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(t, dtype=np.float64) * 1e6).astype(np.int64)


@dataclass
class CustomBenchmark:
    """Your own scans and poses, prepared like every other benchmark (see the module docstring).

    Args:
        root: the raw data (only read). prepared_dir: where everything derived goes (not inside root).
        scans: a :class:`ScanReader`. scan_times: ``StemTimestamps`` | ``StemFrameIndex``.
        poses: ``CsvPoses`` | ``TumPoses`` | ``KittiPoses``. sensor_to_pose: 4x4 (row-major nested list)
            taking scan coordinates into the pose frame (KITTI: velodyne -> camera 0); null: identity.
        max_pose_gap_s: a scan between two poses further apart than this has no pose (an error).
        submaps: ``SingleScan`` | ``AccumulatedSubmaps``. pipeline: a :class:`CloudPipeline`.
        split: ``TraversalSplit`` | ``TimeSplit`` (how the validation and test sets are organised).
        runs / train_runs / eval_runs: run names (null: all; ``train_runs: []``: evaluation only).
        test_regions / val_regions: squares ``[northing, easting, half_size]``; null: one chosen from
            the data (``test_half_size`` / ``val_half_size``); ``[]``: none (no test area: the test set
            is every submap of the evaluation runs; no validation).
        positive_radius / negative_radius: training tuples; eval_radius: true neighbours of the sets.
        images: an :class:`ImageSource`, or null (LiDAR only).
    """

    root: str
    prepared_dir: str
    scans: Any = field(default_factory=ScanReader)
    scan_times: Any = field(default_factory=StemTimestamps)
    poses: Any = None
    submaps: Any = field(default_factory=SingleScan)
    pipeline: Any = field(default_factory=CloudPipeline)
    split: Any = field(default_factory=TimeSplit)
    scan_dir: str = "scans"
    sensor_to_pose: Any = None
    max_pose_gap_s: float = 1.0
    runs: Any = None
    train_runs: Any = None
    eval_runs: Any = None
    test_regions: Any = None
    test_half_size: float = 100.0
    val_regions: Any = None
    val_half_size: float = 50.0
    positive_radius: float = 10.0
    negative_radius: float = 50.0
    eval_radius: float = 25.0
    images: Any = None
    seed: int = 0

    def __post_init__(self) -> None:
        if self.poses is None:
            raise ValueError("poses: choose a pose reader (data/poses=csv | tum | kitti)")
        for key in ("runs", "train_runs", "eval_runs", "test_regions", "val_regions", "sensor_to_pose"):
            v = getattr(self, key)
            if v is not None and not isinstance(v, (str, bytes)):
                setattr(self, key, [list(x) if hasattr(x, "__iter__") and not isinstance(x, str) else x for x in v])
        for key in (
            "positive_radius",
            "negative_radius",
            "eval_radius",
            "test_half_size",
            "val_half_size",
            "max_pose_gap_s",
        ):
            setattr(self, key, number(key, getattr(self, key), minimum=0, strict_min=True))
        if self.negative_radius < self.positive_radius:
            raise ValueError(
                f"negative_radius ({self.negative_radius}) must be >= positive_radius ({self.positive_radius})"
            )
        for key in ("test_regions", "val_regions"):
            check_regions(key, getattr(self, key))
        if self.sensor_to_pose is not None and np.asarray(self.sensor_to_pose, dtype=np.float64).shape != (4, 4):
            raise ValueError(f"sensor_to_pose must be a 4x4 matrix (nested rows) or null, got {self.sensor_to_pose}")
        root, prep = Path(self.root).absolute(), Path(self.prepared_dir).absolute()
        if prep == root or root in prep.parents:
            raise ValueError(
                f"prepared_dir ({prep}) lies inside root ({root}); the source folder is only read, "
                "so the prepared files need a folder of their own"
            )

    # ------------------------------------------------------------------ paths
    @property
    def _out(self) -> Path:
        return Path(self.prepared_dir)

    def files(self) -> PreparedFiles:
        out = self._out.resolve()
        spec = self._manifest() or {}
        has = spec.get("has", {})
        train = not (self.train_runs is not None and len(self.train_runs) == 0)
        val = train and not (self.val_regions is not None and len(self.val_regions) == 0)
        sets = {
            "test": EvalSetFiles(
                str(out / f"{LOCATION}_evaluation_database.pickle"), str(out / f"{LOCATION}_evaluation_query.pickle")
            )
        }
        sets["trajectory"] = EvalSetFiles(
            str(out / f"{LOCATION}_trajectory_evaluation_database.pickle"),
            str(out / f"{LOCATION}_trajectory_evaluation_query.pickle"),
        )
        if has.get("val", val):
            sets["val"] = EvalSetFiles(
                str(out / f"{LOCATION}_val_evaluation_database.pickle"),
                str(out / f"{LOCATION}_val_evaluation_query.pickle"),
            )
        suffix = has.get("image_suffix", ".png")
        return PreparedFiles(
            cloud_root=str(out),
            image_root=str(out / "images") if self.images is not None else None,
            image_pattern="{run}/{timestamp}" + suffix,
            lidar2image=str(out / LIDAR2IMAGE) if self.images is not None else None,
            train_tuples=str(out / "training_queries.pickle") if train else None,
            val_tuples=str(out / "val_queries.pickle") if has.get("val", val) else None,
            eval_sets=sets,
        )

    def _manifest(self, any_format: bool = False) -> dict | None:
        """The manifest of this layout (``any_format``: of any earlier custom layout too), or None."""
        m = read_manifest(self._out)
        if m is None:
            return None
        fmt = m.get("format")
        ok = fmt == CUSTOM_MANIFEST_FORMAT or (any_format and str(fmt or "").startswith("custom-"))
        return m if ok else None

    def _spec(self) -> dict:
        def describe(v: Any) -> Any:
            if dataclasses.is_dataclass(v) and not isinstance(v, type):
                return {
                    "_target_": f"{type(v).__module__}.{type(v).__qualname__}",
                    **{f.name: describe(getattr(v, f.name)) for f in dataclasses.fields(v)},
                }
            if isinstance(v, (list, tuple)):
                return [describe(x) for x in v]
            return v

        d = describe(self)
        d.pop("root"), d.pop("prepared_dir")
        return json.loads(json.dumps(d, default=str))

    def _source_files(self) -> dict[str, Path]:
        """Every raw file the prepared layout is made from (name relative to ``root`` -> path): each run's
        scans, pose file(s) and images."""
        root = Path(self.root)
        files: dict[str, Path] = {}
        for _, folder in self.list_runs():
            scan_dir = folder / self.scan_dir
            found = list(self.scans.list(scan_dir)) if scan_dir.is_dir() else []
            if self.images is not None and (folder / self.images.folder).is_dir():
                found += [
                    p
                    for p in sorted((folder / self.images.folder).iterdir())
                    if p.is_file() and p.suffix.lower() in self.images.suffixes and not p.name.startswith(".")
                ]
            for attr in ("file", "times_file"):
                rel = getattr(self.poses, attr, None)
                if rel and (folder / rel).is_file():
                    found.append(folder / rel)
            files.update({relative_name(p, root): p for p in found})
        return files

    def _sources(self) -> dict:
        """Content fingerprints of the raw data (:mod:`minklocpp.data.sources`): a record with the SHA-256 of
        every scan, pose file and image, so a changed, new or removed file makes the prepared files stale."""
        return record_sources(self._source_files())

    def prepared_state(self, full: bool = False) -> tuple[str, list[tuple[str, str]]]:
        """(state, changes) of ``prepared_dir``: ``"current"``; ``"missing"`` (no manifest, or one that is not
        complete); ``"old"`` (an earlier manifest format, without content hashes: prepare again); ``"spec"`` (the
        config changed); ``"sources"`` with the changed sources (path, what changed). ``full``: hash every
        source (else an unchanged size and modification time is trusted, :func:`changed_sources`)."""
        old = self._manifest(any_format=True)
        if old is not None and old.get("format") != CUSTOM_MANIFEST_FORMAT:
            return "old", []
        m = self._manifest()
        if not m or m.get("complete") is not True:
            return "missing", []
        if m.get("spec") != self._spec():
            return "spec", []
        changes = changed_sources(m.get("sources") or {}, self._source_files(), full)
        return ("sources", changes) if changes else ("current", [])

    def is_prepared(self, full: bool = False) -> bool:
        try:
            return self.prepared_state(full)[0] == "current"
        except (OSError, DataFormatError):
            return False

    # ------------------------------------------------------------------ reading
    def list_runs(self) -> list[tuple[str, Path]]:
        root = Path(self.root)
        if not root.is_dir():
            raise DataFormatError(f"{root}: data.root is not a folder")
        if (root / self.scan_dir).is_dir():
            found = [(root.resolve().name, root)]
        else:
            found = [(p.name, p) for p in sorted(root.iterdir()) if (p / self.scan_dir).is_dir()]
        if not found:
            raise DataFormatError(
                f"{root}: no '{self.scan_dir}' folder, neither here nor in a sub-folder (data.benchmark.scan_dir)"
            )
        if self.runs is not None:
            names = [n for n, _ in found]
            unknown = [r for r in self.runs if str(r) not in names]
            if unknown:
                raise DataFormatError(f"{root}: data.benchmark.runs names {unknown}, the runs here are {names}")
            found = [(n, p) for n, p in found if n in {str(r) for r in self.runs}]
        return found

    def survey(self, problem: Problems = _raise) -> list[RunSurvey]:
        """Every run's poses, scans (with a time and a pose) and images; each problem is passed to
        ``problem(where, message)`` (default: raise at the first). Scans without a pose are dropped."""
        extr = np.asarray(self.sensor_to_pose, dtype=np.float64) if self.sensor_to_pose is not None else np.eye(4)
        out = []
        for name, folder in self.list_runs():
            try:
                traj = self.poses(folder)
            except DataFormatError as e:
                where, _, msg = str(e).partition(": ")
                problem(where, msg)
                continue
            except ValueError as e:
                problem("data.benchmark.poses", str(e))
                continue
            for msg in traj.order_problems()[:20]:
                problem(traj.source, f"poses out of time order: {msg}")
            if len(traj.order_problems()) > 20:
                problem(traj.source, f"... {len(traj.order_problems()) - 20} more poses out of time order")
            if traj.order_problems():
                continue
            files = self.scans.list(folder / self.scan_dir)
            if not files:
                problem(folder / self.scan_dir, f"no scan files with suffixes {list(self.scans.suffixes)}")
                continue
            try:
                times = self.scan_times(files, traj)
            except DataFormatError:
                # name every file whose name gives no time, then go on with the others
                times = np.full(len(files), np.nan)
                for i, f in enumerate(files):
                    try:
                        times[i] = self.scan_times([f], traj)[0]
                    except DataFormatError as e:
                        where, _, msg = str(e).partition(": ")
                        problem(where, msg)
                keep_named = np.isfinite(times) | isinstance(self.scan_times, StemFrameIndex)
                files, times = [f for f, k in zip(files, keep_named) if k], times[keep_named]
            poses, planar, ok = interpolate_poses(traj, times, float(self.max_pose_gap_s))
            for i in np.flatnonzero(~ok)[:20]:
                t = times[i]
                why = (
                    "its frame number is past the last pose"
                    if not np.isfinite(t)
                    else (
                        f"t = {t:.6f} s lies outside the poses ({traj.times[0]:.6f} .. {traj.times[-1]:.6f} s)"
                        if t < traj.times[0] or t > traj.times[-1]
                        else f"t = {t:.6f} s falls in a gap of more than {self.max_pose_gap_s} s between poses"
                    )
                )
                problem(files[i], f"scan without a pose: {why} (data.benchmark.max_pose_gap_s)")
            if (~ok).sum() > 20:
                problem(folder / self.scan_dir, f"... {int((~ok).sum()) - 20} more scans without a pose")
            order = np.argsort(times[ok], kind="stable")
            keep = np.flatnonzero(ok)[order]
            if keep.size > 1:
                dup = np.flatnonzero(np.diff(_us(times[keep])) == 0)
                for j in dup[:5]:
                    problem(files[keep[j + 1]], f"same timestamp (to the microsecond) as {files[keep[j]].name}")
                if dup.size:
                    continue
            s = RunSurvey(name, folder, traj, [files[i] for i in keep], times[keep], poses[keep] @ extr, planar[keep])
            if self.images is not None:
                self._survey_images(s, problem)
            out.append(s)
        return out

    def _survey_images(self, s: RunSurvey, problem: Problems) -> None:
        folder = s.folder / self.images.folder
        if not folder.is_dir():
            problem(folder, "image folder missing (data.benchmark.images.folder; images: null for LiDAR only)")
            return
        files = sorted(
            p for p in folder.iterdir() if p.suffix.lower() in self.images.suffixes and not p.name.startswith(".")
        )
        if not files:
            problem(folder, f"no images with suffixes {list(self.images.suffixes)}")
            return
        suffixes = sorted({p.suffix for p in files})
        if len(suffixes) > 1:
            problem(folder, f"images of several suffixes {suffixes}; one run's images must share one")
            return
        try:
            times = (self.images.times or self.scan_times)(files, s.trajectory)
        except DataFormatError as e:
            where, _, msg = str(e).partition(": ")
            problem(where, msg)
            return
        s.image_files, s.image_times = files, np.asarray(times, dtype=np.float64)

    # ------------------------------------------------------------------ building
    def plan(self, surveys: list[RunSurvey]) -> tuple[list[RunElements], dict[str, list]]:
        """Submaps of every run: (elements, run -> list of SubmapPlan)."""
        elements, plans = [], {}
        for s in surveys:
            p = self.submaps.plan(s.planar)
            plans[s.name] = p
            anchors = np.asarray([x.anchor for x in p], dtype=np.int64)
            ts = _us(s.times[anchors])
            rel = [f"{LOCATION}/{s.name}/submaps/{int(t)}.bin" for t in ts]
            elements.append(RunElements(s.name, rel, ts, s.times[anchors], s.planar[anchors]))
        return elements, plans

    def _select(self, names: Any, all_names: list[str], key: str) -> list[str]:
        if names is None:
            return list(all_names)
        unknown = [n for n in names if str(n) not in all_names]
        if unknown:
            raise ValueError(f"data.benchmark.{key}: unknown runs {unknown}; the runs are {all_names}")
        return [str(n) for n in names]

    def areas(self, elements: list[RunElements]) -> tuple[list, list, list[str], list[str]]:
        """(test squares, validation squares, training runs, evaluation runs)."""
        names = [e.name for e in elements]
        train_runs, eval_runs = (
            self._select(self.train_runs, names, "train_runs"),
            self._select(self.eval_runs, names, "eval_runs"),
        )
        by = {e.name: e for e in elements}
        if self.test_regions is None:
            pos = np.concatenate([by[n].planar for n in eval_runs]) if eval_runs else np.zeros((0, 2))
            if pos.shape[0] == 0:
                raise ValueError("data.benchmark.eval_runs: no submaps to choose a test area from")
            test = [densest_square(pos, float(self.test_half_size), (), "data.benchmark.test_regions")]
        else:
            test = [list(map(float, r)) for r in self.test_regions]
        if not train_runs:
            return test, [], train_runs, eval_runs
        if self.val_regions is None:
            pos = np.concatenate([by[n].planar for n in train_runs])
            pos = pos[~in_squares(pos, test)]
            if pos.shape[0] == 0:
                raise ValueError("data.benchmark.test_regions cover every training submap; nothing is left to train on")
            val = [densest_square(pos, float(self.val_half_size), test, "data.benchmark.val_regions")]
        else:
            val = [list(map(float, r)) for r in self.val_regions]
        return test, val, train_runs, eval_runs

    def build(self, surveys: list[RunSurvey]) -> dict:
        """Tuples, evaluation sets and the image index, in memory; raises ValueError / DataFormatError
        naming the key or file when something would not make a usable benchmark."""
        elements, plans = self.plan(surveys)
        by = {e.name: e for e in elements}
        test, val, train_runs, eval_runs = self.areas(elements)
        out: dict[str, Any] = {
            "elements": elements,
            "plans": plans,
            "test_regions": test,
            "val_regions": val,
            "summary": {},
        }
        summary = out["summary"]
        self._set_summary = {}
        summary["runs"] = {e.name: len(e) for e in elements}
        summary["test_regions"], summary["val_regions"] = test, val

        def tuples_of(sel: list[RunElements], what: str) -> dict:
            rel = [r for e in sel for r in e.rel_paths]
            if not rel:
                raise ValueError(f"data.benchmark: no {what} submaps (check test_regions / val_regions / train_runs)")
            ts = np.concatenate([e.timestamps for e in sel])
            pos = np.concatenate([e.planar for e in sel])
            t = build_training_tuples(rel, ts, pos, float(self.positive_radius), float(self.negative_radius))
            with_pos = sum(1 for x in t.values() if x.positives.size)
            if with_pos == 0:
                raise ValueError(
                    f"data.benchmark: no {what} submap has a positive within positive_radius = {self.positive_radius} m"
                )
            summary[f"{what}_tuples"], summary[f"{what}_with_positives"] = len(t), with_pos
            return t

        if train_runs:
            train = [by[n].take(~in_squares(by[n].planar, test + val)) for n in train_runs]
            out["train"] = tuples_of(train, "training")
            if val:
                val_sel = [
                    by[n].take(in_squares(by[n].planar, val) & ~in_squares(by[n].planar, test)) for n in train_runs
                ]
                out["val"] = tuples_of(val_sel, "validation")
                out["val_sets"] = self._sets([e for e in val_sel if len(e)], "val")
        test_sel = [by[n].take(in_squares(by[n].planar, test)) if test else by[n] for n in eval_runs]
        out["test_sets"] = self._sets([e for e in test_sel if len(e)], "test")
        out["trajectory_sets"] = self._trajectory_set([by[n] for n in eval_runs])
        summary["sets"] = dict(self._set_summary)
        if self.images is not None:
            out["index"], out["images"] = self._image_index(surveys, elements)
            summary["images"] = len(out["images"])
        return out

    def _sets(self, runs: list[RunElements], name: str) -> tuple[list[dict], list[dict]]:
        """The split's evaluation sets, without the queries that have no true neighbour (the protocol
        would skip them; the ``trajectory`` set keeps every submap for the loop-closure protocol)."""
        db, q = self.split.evaluation_sets(runs, float(self.eval_radius))
        n_q = sum(len(s) for s in q)
        kept = []
        for n, s in enumerate(q):
            rows = [e for e in s.values() if any(e.get(m) for m in range(len(q)) if m != n)]
            kept.append(dict(enumerate(rows)))
        n_pos = sum(len(s) for s in kept)
        self_summary = {
            "database": sum(len(s) for s in db),
            "queries": n_pos,
            "queries_without_neighbour_dropped": n_q - n_pos,
        }
        self._set_summary[name] = self_summary
        if n_pos == 0:
            raise ValueError(
                f"data.benchmark: the {name} set has no query with a true neighbour within eval_radius = "
                f"{self.eval_radius} m "
                f"({self_summary}); widen the {name} squares, change the split or the radius"
            )
        return db, kept

    @staticmethod
    def _trajectory_set(runs: list[RunElements]) -> tuple[list[dict], list[dict]]:
        """Every submap of the evaluation runs as one database per run, no queries: the whole
        trajectories, for ``eval.py eval_set=trajectory eval.loop_closure.enabled=true``."""
        db = [
            {
                i: {"query": rel, "northing": float(p[0]), "easting": float(p[1])}
                for i, (rel, p) in enumerate(zip(r.rel_paths, r.planar))
            }
            for r in runs
        ]
        return db, [{} for _ in runs]

    def _image_index(
        self, surveys: list[RunSurvey], elements: list[RunElements]
    ) -> tuple[dict[int, list[int]], dict[str, Path]]:
        """lidar->image index over all runs, and prepared image name -> source file."""
        index: dict[int, list[int]] = {}
        copies: dict[str, Path] = {}
        seen: dict[int, str] = {}
        for s, e in zip(surveys, elements):
            if not s.image_files:
                raise DataFormatError(f"{s.folder / self.images.folder}: no usable images for run {s.name}")
            img_us = _us(s.image_times)
            by_us = dict(zip(img_us.tolist(), s.image_files))
            near = nearest_in_time(e.timestamps, img_us, int(self.images.num_images))
            far = np.abs(near[:, 0] - e.timestamps) > float(self.images.max_dt_s) * 1e6
            if far.any():
                i = int(np.flatnonzero(far)[0])
                raise DataFormatError(
                    f"{s.folder / self.images.folder}: {int(far.sum())} of {len(e)} submaps have no image within "
                    f"{self.images.max_dt_s} s (data.benchmark.images.max_dt_s), e.g. the submap at t = "
                    f"{e.times[i]:.6f} s "
                    f"(closest image {abs(int(near[i, 0]) - int(e.timestamps[i])) / 1e6:.3f} s away)"
                )
            for t, row in zip(e.timestamps.tolist(), near):
                if t in seen:
                    raise DataFormatError(
                        f"{s.folder}: submap timestamp {t} us also occurs in run {seen[t]}; the lidar->image index "
                        "is keyed by the timestamp alone, so runs with images must not share timestamps"
                    )
                seen[t] = s.name
                index[int(t)] = [int(x) for x in row]
                for x in row:
                    copies[f"{s.name}/{int(x)}{by_us[int(x)].suffix}"] = by_us[int(x)]
        return index, copies

    # ------------------------------------------------------------------ preparing
    def _rng(self, run: str, ts: int) -> np.random.Generator:
        return np.random.default_rng([int(self.seed), int(ts) & 0x7FFFFFFFFFFFFFFF, zlib.crc32(run.encode())])

    def make_submap(self, s: RunSurvey, plan, ts: int, with_transform: bool = False):  # noqa: ANN001, ANN201
        """Read the plan's scans (a SubmapPlan), move them into the anchor's frame, run the pipeline: the (P, 3)
        cloud, or with ``with_transform`` (cloud, centroid (3,) metres, metres_per_unit) as
        :meth:`CloudPipeline.with_transform`."""
        anchor_inv = np.linalg.inv(s.poses[plan.anchor])
        parts = []
        for m in plan.members:
            pts = self.scans(s.files[m]).astype(np.float64)
            if m != plan.anchor:
                T = anchor_inv @ s.poses[m]
                pts[:, :3] = pts[:, :3] @ T[:3, :3].T + T[:3, 3]
            parts.append(pts)
        try:
            out = self.pipeline.with_transform(np.concatenate(parts), self._rng(s.name, ts))
            return out if with_transform else out[0]
        except ValueError as e:
            raise DataFormatError(f"{s.files[plan.anchor]}: cannot make a submap ({e}; data.benchmark.pipeline)") from e

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        """Check everything, then write the clouds, the image copies, the pickles and the manifest. Prepared
        files whose sources all hash as recorded are kept (unless ``force``); a changed source is named in
        the log and in the summary's ``reprepared_because``, and everything is prepared again."""
        state, changes = self.prepared_state(full=True)
        if state == "current" and not force:
            return self._manifest()["summary"]
        because = [f"{where}: {why}" for where, why in changes]
        if state == "old":
            because = [
                f"{self._out / MANIFEST}: written by an earlier version (format {self._old_format()}, "
                f"{self._old_lacks()}; this version writes {CUSTOM_MANIFEST_FORMAT})"
            ]
        warn_reprepare(self.prepared_dir, because)
        t0 = time.perf_counter()
        surveys = self.survey()
        build = self.build(surveys)
        out = self._out
        clean_staging(out)  # a killed prepare's leftovers are its own, not files prepare did not write
        if out.exists() and any(out.iterdir()) and self._manifest(any_format=True) is None:
            raise FileExistsError(
                f"{out}: holds files minklocpp prepare did not write (no {MANIFEST}); nothing was written. "
                "Set data.prepared_dir to an empty or new folder"
            )
        sources = self._sources()
        files = self.files()
        pickles: dict[Path, bytes] = {}
        if "train" in build:
            pickles[Path(files.train_tuples)] = pickle.dumps(build["train"], protocol=4)
        has_val = "val" in build
        val_files = EvalSetFiles(
            str(out.resolve() / f"{LOCATION}_val_evaluation_database.pickle"),
            str(out.resolve() / f"{LOCATION}_val_evaluation_query.pickle"),
        )
        if has_val:
            pickles[out.resolve() / "val_queries.pickle"] = pickle.dumps(build["val"], protocol=4)
            pickles[Path(val_files.database)] = pickle.dumps(build["val_sets"][0], protocol=4)
            pickles[Path(val_files.query)] = pickle.dumps(build["val_sets"][1], protocol=4)
        pickles[Path(files.eval_sets["test"].database)] = pickle.dumps(build["test_sets"][0], protocol=4)
        pickles[Path(files.eval_sets["test"].query)] = pickle.dumps(build["test_sets"][1], protocol=4)
        pickles[Path(files.eval_sets["trajectory"].database)] = pickle.dumps(build["trajectory_sets"][0], protocol=4)
        pickles[Path(files.eval_sets["trajectory"].query)] = pickle.dumps(build["trajectory_sets"][1], protocol=4)
        suffix = ".png"
        if self.images is not None:
            suffixes = {Path(k).suffix for k in build["images"]}
            if len(suffixes) > 1:
                raise DataFormatError(
                    f"{self.root}: the runs' images have different suffixes {sorted(suffixes)}; the prepared layout "
                    "needs one"
                )
            suffix = suffixes.pop() if suffixes else suffix
            pickles[out.resolve() / LIDAR2IMAGE] = pickle.dumps(build["index"], protocol=4)
        head = {
            "format": CUSTOM_MANIFEST_FORMAT,
            "spec": self._spec(),
            "sources": sources,
            "has": {"val": has_val, "image_suffix": suffix},
        }
        # clouds: built into a staging folder first, so a scan that fails to read or to make a submap
        # (named in the error) leaves the prepared folder as it was
        elements, plans = build["elements"], build["plans"]
        n_total = sum(len(e) for e in elements)
        raw_points = []
        transforms: dict[str, list[tuple[np.ndarray, float]]] = {s.name: [] for s in surveys}
        created = not out.exists()
        staging = out / f"{STAGING_PREFIX}{os.getpid()}"
        bar = tqdm(total=n_total, desc="submaps", unit="submap", disable=not progress)
        try:
            atomic_write_json(staging / STAGING_MARKER, process_identity(), indent=None)
            for s, e in zip(surveys, elements):
                for plan, rel, ts in zip(plans[s.name], e.rel_paths, e.timestamps.tolist()):
                    cloud, centroid, metres_per_unit = self.make_submap(s, plan, ts, True)
                    transforms[s.name].append((centroid, metres_per_unit))
                    raw_points.append(cloud.shape[0])
                    write_cloud_bin(staging / rel, cloud)
                    bar.update()
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            if created:
                shutil.rmtree(out, ignore_errors=True)
            raise
        finally:
            bar.close()
        atomic_write_json(out / MANIFEST, {**head, "complete": False})
        for e in elements:
            for rel in e.rel_paths:
                (out / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(staging / rel, out / rel)
        shutil.rmtree(staging, ignore_errors=True)
        metric = self._write_metric(surveys, elements, plans, transforms)
        for name, src in build.get("images", {}).items():
            atomic_write_bytes(out / "images" / name, src.read_bytes(), fsync=False)
        for path, data in pickles.items():
            atomic_write_bytes(path, data)
        summary = {
            **build["summary"],
            "submaps": n_total,
            "points_per_submap": {"min": int(min(raw_points)), "max": int(max(raw_points))},
            "metric": metric,
            "seconds": round(time.perf_counter() - t0, 2),
            **({"reprepared_because": because} if because else {}),
        }
        summary = json.loads(json.dumps(summary, default=str))
        atomic_write_json(
            out / MANIFEST,
            {**head, "complete": True, "summary": summary, "prepared_from": str(Path(self.root).absolute())},
        )
        return summary

    def _write_metric(
        self,
        surveys: list[RunSurvey],
        elements: list[RunElements],
        plans: dict[str, list],
        transforms: dict[str, list[tuple[np.ndarray, float]]],
    ) -> dict:
        """Write each run's :data:`~minklocpp.data.metric.METRIC_CSV` beside its submaps: the anchor sensor's pose
        (position, heading) and the submap's normalisation; returns the manifest summary's ``metric`` entry."""
        files, tilts = [], []
        for s, e in zip(surveys, elements):
            anchors = [p.anchor for p in plans[s.name]]
            north, east, heading, tilt = sensor_rows(s.poses[anchors], s.trajectory.planar_axes)
            rows = transforms[s.name]
            table = MetricTable(
                e.timestamps.copy(),
                north,
                east,
                heading,
                np.asarray([c for c, _ in rows], dtype=np.float64).reshape(-1, 3),
                np.asarray([m for _, m in rows], dtype=np.float64),
                np.full(len(rows), bool(self.pipeline.negate)),
            )
            path = self._out / LOCATION / s.name / METRIC_CSV
            write_metric_csv(path, table)
            files.append(relative_name(path, self._out))
            tilts.append(float(tilt.max()) if tilt.size else 0.0)
            if tilt.size and tilt.max() > MAX_TILT_DEG:
                log.warning(
                    "%s: %d of %d submaps' sensors lean more than %.0f degrees from the map's up (at most "
                    "%.1f); the metric file keeps position and heading only, so verification treats their "
                    "roll and pitch as scene (check data.benchmark.sensor_to_pose and poses.planar)",
                    path,
                    int((tilt > MAX_TILT_DEG).sum()),
                    tilt.size,
                    MAX_TILT_DEG,
                    float(tilt.max()),
                )
        return {
            "files": files,
            "frame": "the anchor scan's sensor frame",
            "max_tilt_deg": round(max(tilts, default=0.0), 3),
        }

    def _old_format(self) -> str:
        return str(self._manifest(any_format=True).get("format"))

    def _old_lacks(self) -> str:
        """What an earlier manifest format lacks, in words."""
        return "no metric files" if self._old_format() == "custom-3" else "no content hashes of the sources"

    # ------------------------------------------------------------------ validation
    def validate_raw(self, report) -> None:  # noqa: ANN001 - a minklocpp.data.validate.Report
        """Every problem of the raw data: pose files, poses out of time order, scans without a pose,
        unreadable or empty scans, images that do not match the submaps' times, and what ``build``
        rejects (areas, tuples, sets)."""
        try:
            surveys = self.survey(lambda where, msg: report.error(where, msg))
        except DataFormatError as e:
            where, _, msg = str(e).partition(": ")
            report.error(where, msg)
            return
        for s in surveys:
            report.checked["pose files"] += 1
            for f in tqdm(s.files, desc=f"scans {s.name}", leave=False, disable=True):
                report.checked["scans"] += 1
                try:
                    pts = self.scans(f)
                except DataFormatError as e:
                    report.error(f, str(e).split(": ", 1)[-1])
                    continue
                if pts.shape[0] == 0 or not np.isfinite(pts[:, :3]).any():
                    report.error(f, "no finite point")
            report.checked["images"] += len(s.image_files)
        if not surveys:
            return
        try:
            self.build(surveys)
        except (DataFormatError, ValueError) as e:
            where, sep, msg = str(e).partition(": ")
            report.error(where if sep else "data.benchmark", msg if sep else str(e))
        else:
            self._validate_prepared(report)

    def _validate_prepared(self, report) -> None:  # noqa: ANN001 - a minklocpp.data.validate.Report
        """Whether the prepared files are those of the raw data now: every source hashed against the manifest."""
        state, changes = self.prepared_state(full=True)
        for where, why in changes:
            report.error(
                where,
                f"{why}; the prepared files in {self.prepared_dir} were made from the old one: run prepare.py again",
            )
        if state == "old":
            lacks = self._old_lacks().replace("no ", "without ", 1)
            report.info(
                self._out / MANIFEST,
                f"written by an earlier version (format {self._old_format()}, {lacks}): "
                "prepare.py prepares the data again",
            )
        elif state in ("missing", "spec"):
            what = "the submaps, tuples, evaluation sets" + (" and the image index" if self.images else "")
            report.info(self.prepared_dir, f"prepare.py builds {what} here")
