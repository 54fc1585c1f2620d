"""The public entry point: :class:`SyntheticTownGenerator` writes the synthetic multimodal benchmark.

Output, in exactly the PointNetVLAD / MinkLoc++ layout (the same readers serve real Oxford)::

    <root>/oxford/<run>/pointcloud_20m_10overlap/<timestamp>.bin   training submaps, 10 m apart, 20 m long
    <root>/oxford/<run>/pointcloud_locations_20m_10overlap.csv
    <root>/oxford/<run>/pointcloud_20m/<timestamp>.bin             evaluation submaps, 20 m apart (disjoint)
    <root>/oxford/<run>/pointcloud_locations_20m.csv
    <root>/oxford/<run>/pointcloud_poses_20m.csv                   true pose of each evaluation submap (``write_poses``)
    <image_root>/<run>/<timestamp>.png                             camera frames along the whole route
    <root>/synthetic.json                                          manifest, written last

Tuples, evaluation pickles and the lidar->image index are not written here: the shared ``prepare``
code builds them from this raw layout exactly as for real Oxford.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import multiprocessing
import os
import re
import shutil
import signal
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone
from pathlib import Path

import numpy as np
from tqdm import tqdm

from minklocpp.data.conditions import POSES_CSV, Poses, write_poses_csv
from minklocpp.data.formats import Locations, write_cloud_bin, write_image, write_locations_csv
from minklocpp.data.preprocess import SubmapPreprocessor
from minklocpp.io import atomic_write_text
from minklocpp.data.synthetic.camera import CameraConfig, render_frames
from minklocpp.data.synthetic.conditions import CONDITIONS
from minklocpp.data.synthetic.lidar import LidarConfig, ScanCache
from minklocpp.data.synthetic.regions import in_boxes, to_local
from minklocpp.data.synthetic.scene import RunScene, no_murals, place_murals
from minklocpp.data.synthetic.submaps import count_distinct, density_line, density_summary, make_submap
from minklocpp.data.synthetic.town import Town, TownConfig, route_polygon, sample_cars
from minklocpp.data.synthetic.trajectory import Trajectory, TrajectoryConfig, centreline, make_trajectory

TRAIN_FOLDER, TRAIN_CSV = "pointcloud_20m_10overlap", "pointcloud_locations_20m_10overlap.csv"
EVAL_FOLDER, EVAL_CSV = "pointcloud_20m", "pointcloud_locations_20m.csv"
MANIFEST = "synthetic.json"
MANIFEST_VERSION = 1
_FRAMES_PER_BATCH = 16  # frames rendered together (speed only; each has its own noise generator)

# Four test boxes and one validation box on the default town's 3.2 km route, in UTM
# (northing, easting, half size m), like PointNetVLAD's four +-150 m Oxford boxes (scaled to this
# denser town). They hold about 25 % and 10 % of the route; the rest is the training area.
DEFAULT_TEST_REGIONS: list[list[float]] = [
    [5735210.0, 619930.0, 75.0],
    [5735300.0, 619720.0, 75.0],
    [5735150.0, 620150.0, 75.0],
    [5734940.0, 620070.0, 75.0],
]
DEFAULT_VAL_REGIONS: list[list[float]] = [[5734880.0, 619770.0, 75.0]]


@dataclass
class SyntheticTownGenerator:
    """Synthetic stand-in for Oxford RobotCar (PointNetVLAD clouds + centre-camera images).

    A procedural town (street grid, buildings with varied footprints, heights, set-backs, gaps and
    textured façades, lamps, trees, signs, walls, fences, hedges) is traversed ``len(conditions)``
    times along one loop route. Each traversal has its own condition (light and weather for the
    camera, weather returns for the LiDAR), lane offset, start point, speed, GPS error and parked
    cars. LiDAR submaps are accumulated pushbroom scans of ``submap_length_m`` of trajectory,
    ground-removed, downsampled to ``num_points`` and normalised by
    :class:`~minklocpp.data.preprocess.SubmapPreprocessor`; camera frames are rendered along the
    whole route with interleaved timestamps, so the images closest in time to a submap show its place.

    ``test_regions`` / ``val_regions`` are lists of ``[northing, easting, half_size_m]`` squares (the
    same keys as for real Oxford); the training area is the rest of the route. None (the config's value)
    gives the default town's squares, :data:`DEFAULT_TEST_REGIONS` / :data:`DEFAULT_VAL_REGIONS`, which are
    defined here only; :class:`minklocpp.data.benchmark.SyntheticBenchmark` prepares the data with them.

    ``image_shortcut`` (off by default) is the knob for a controlled dominating-modality experiment:
    luminous murals (0.5-20 m high) are painted on every façade facing the route **in the training
    area only** (outside every test and validation box), and no frame taken within
    ``shortcut_margin_m`` of a held-out box shows them, so no evaluation image ever does. A mural's
    colour code is a smooth function of the route arc length, so it identifies the place, is the same
    in every traversal and changes little over 10 m; it has no geometry (the LiDAR does not see it)
    and is emissive, so it looks the same in every condition, night included. An image branch can
    therefore overfit to it on training data while it is absent at validation and test time.

    Attributes:
        seed: everything is a deterministic function of the config (same seed -> identical bytes).
        conditions: one traversal per entry, names from :data:`CONDITIONS`.
        num_points: points per submap.
        submap_length_m, train_spacing_m, eval_spacing_m: submap length and spacing of the training
            (overlapping) and evaluation (disjoint) submaps.
        ground_height_m: ground-removal threshold of the preprocessor.
        occupancy: (low, high) fraction of occupied parking slots, drawn per traversal.
        first_date: date of the first traversal; later ones follow 5-40 days apart.
        reference_spacing_m: a dense reference traversal (the seasons variant, ``data=synthetic_seasons``):
            traversal ``reference_run`` gets evaluation submaps every this many metres instead of every
            ``eval_spacing_m``, so that a criterion of a few metres (5 m and 10 degrees) measures descriptors,
            not sampling; None (the standard town): every traversal is sampled alike.
        reference_run: the index (into ``conditions``) of that traversal.
        reverse_runs: indices (into ``conditions``) of traversals driven the other way round the loop (clockwise, in
            the lane on the other side of the street), so that their places are revisited at ~180 degrees
            (``data=synthetic_reverse``); empty (the standard town): every traversal drives counter-clockwise.
        write_poses: also write ``pointcloud_poses_20m.csv`` per traversal: the true pose of every evaluation
            submap (northing, easting and heading, without the GPS error of the locations CSV), the ground
            truth of the pose criterion (:class:`minklocpp.data.conditions.PoseFiles`).
        distinct_points: refill a submap that the preprocessor's [-1, 1] box leaves short of ``num_points`` with the
            other non-ground returns inside the box instead of duplicates (:mod:`~minklocpp.data.synthetic.submaps`;
            the dense variants, ``data=synthetic_dense``); False (the standard town): the preprocessor as it is.
            Either way the summary counts the distinct points of every written submap (``submap_points``).
        workers: processes used by :meth:`generate` (0 or 1: in this process). Does not change the output.
            Workers are spawned, so a script calling :meth:`generate` needs the usual
            ``if __name__ == "__main__":`` guard. They never outlive the call: SIGTERM, SIGINT or an
            error stops them, and on Linux they die with the calling process however it dies.
    """

    seed: int = 2014
    conditions: list[str] = field(default_factory=lambda: ["day", "overcast", "night", "rain", "snow"])
    num_points: int = 4096
    submap_length_m: float = 20.0
    train_spacing_m: float = 10.0
    eval_spacing_m: float = 20.0
    ground_height_m: float = 0.25
    test_regions: list[list[float]] | None = None
    val_regions: list[list[float]] | None = None
    image_shortcut: bool = False
    shortcut_margin_m: float = 15.0
    occupancy: tuple[float, float] = (0.35, 0.85)
    first_date: str = "2014-05-19"
    reference_spacing_m: float | None = None
    reference_run: int = 0
    reverse_runs: list[int] = field(default_factory=list)
    write_poses: bool = False
    distinct_points: bool = False
    workers: int = 2
    town: TownConfig = field(default_factory=TownConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    lidar: LidarConfig = field(default_factory=LidarConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)

    def __post_init__(self) -> None:
        # accept plain mappings / sequences (Hydra, JSON) for the nested configs and tuple fields
        for f in dataclasses.fields(self):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            value = getattr(self, f.name)
            if dataclasses.is_dataclass(default):
                setattr(self, f.name, _as_dataclass(type(default), value))
            else:
                setattr(self, f.name, _plain(value, default))
        test = DEFAULT_TEST_REGIONS if self.test_regions is None else self.test_regions
        val = DEFAULT_VAL_REGIONS if self.val_regions is None else self.val_regions
        self.test_regions = [[float(x) for x in b] for b in test]
        self.val_regions = [[float(x) for x in b] for b in val]
        unknown = [c for c in self.conditions if c not in CONDITIONS]
        if unknown:
            raise ValueError(f"unknown conditions {unknown}; known: {sorted(CONDITIONS)}")
        if not self.conditions:
            raise ValueError("conditions must name at least one traversal")
        if self.reference_spacing_m is not None and not float(self.reference_spacing_m) > 0:
            raise ValueError(f"reference_spacing_m must be > 0 or null, got {self.reference_spacing_m}")
        if not 0 <= int(self.reference_run) < len(self.conditions):
            raise ValueError(
                f"reference_run must index one of the {len(self.conditions)} conditions, got {self.reference_run}"
            )
        self.reverse_runs = [int(i) for i in self.reverse_runs]
        bad = [i for i in self.reverse_runs if not 0 <= i < len(self.conditions)]
        if bad or len(set(self.reverse_runs)) != len(self.reverse_runs):
            raise ValueError(
                f"reverse_runs must be distinct indices of the {len(self.conditions)} conditions, "
                f"got {self.reverse_runs}"
            )
        for name in ("test_regions", "val_regions"):
            if any(len(b) != 3 for b in getattr(self, name)):
                raise ValueError(f"{name} entries must be [northing, easting, half_size_m]")

    # ------------------------------------------------------------------ config views

    def regions(self) -> dict[str, list[list[float]]]:
        """The held-out boxes, ``{"test_regions": [[n, e, half], ...], "val_regions": [...]}`` (UTM metres)."""
        return {
            "test_regions": [list(b) for b in self.test_regions],
            "val_regions": [list(b) for b in self.val_regions],
        }

    def plan(self) -> list[RunPlan]:
        """What :meth:`generate` writes, per traversal: run name, condition, trajectory, submap and
        camera-frame run distances, timestamps and recorded positions (cheap: no geometry)."""
        return list(_plans(_config_key(self)))

    def raw_submap(self, run: int, s: float, condition: str | None = None) -> np.ndarray:
        """The accumulated pushbroom scans of a submap before preprocessing, in its local frame
        (x along the heading, y left, z up, metres; ground and weather returns included).

        Args:
            run: traversal index; s: run distance of the submap centre (see :meth:`plan`).
            condition: weather to scan under instead of the run's own (same scene, poses and noise draws).

        Returns:
            (N, 3) float64.
        """
        key = _config_key(self)
        plan = _plans(key)[run]
        cond = CONDITIONS[condition or plan.condition]
        cache = ScanCache(_run_scene(key, run), plan.trajectory, cond, self.lidar, [self.seed, 6, run])
        return cache.submap(float(s), self.submap_length_m)

    def render_image(self, run: int, frame: int, condition: str | None = None) -> np.ndarray:
        """Camera frame ``frame`` of traversal ``run`` (as written by :meth:`generate`), optionally
        under another condition (same scene and pose). Returns (H, W, 3) uint8."""
        key = _config_key(self)
        plan = _plans(key)[run]
        cond = CONDITIONS[condition or plan.condition]
        xy, hd = plan.trajectory.pose(plan.image_s[frame : frame + 1])
        rng = np.random.default_rng([self.seed, 8, run, frame])
        sky_phase = np.random.default_rng([self.seed, 5, run]).uniform(0, 2 * np.pi, 3)
        return render_frames(_run_scene(key, run), xy, hd, cond, [rng], self.camera, sky_phase)[0]

    def config_dict(self) -> dict:
        """The config as plain JSON-able data, reduced to what changes the output (see :func:`_identity`)."""
        d = _identity(json.loads(json.dumps(dataclasses.asdict(self))))
        if self.image_shortcut:
            d["murals_version"] = MURALS_VERSION
        return d

    def is_complete(self, root: str | os.PathLike, image_root: str | os.PathLike | None = None) -> bool:
        """Whether ``root`` holds a complete dataset generated with this config: its manifest exists,
        records this config (and ``image_root``, if given) and every folder holds the promised files."""
        manifest_path = Path(root) / MANIFEST
        if not manifest_path.is_file():
            return False
        old = json.loads(manifest_path.read_text())
        images = Path(image_root).absolute() if image_root is not None else Path(old.get("image_root", ""))
        return (
            _identity(old.get("config") or {}) == self.config_dict()
            and old.get("image_root") == str(images)
            and _is_complete(old["summary"], Path(root).absolute(), images)
        )

    # ------------------------------------------------------------------ generation

    def generate(
        self, root: str | os.PathLike, image_root: str | os.PathLike, progress: bool = True, overwrite: bool = False
    ) -> dict:
        """Write the dataset (see the module docstring) and return a summary.

        A complete dataset already in ``root`` with the same config and image root is detected from
        ``<root>/synthetic.json`` and reused (``summary["reused"] is True``). A manifest with another
        config raises ``FileExistsError`` unless ``overwrite``, which deletes the run folders that
        manifest lists and this config does not produce. Without a manifest (nothing there, or
        an interrupted generation), everything is (re)written and stray timestamp-named files in the
        generated folders are removed. The manifest is written last.

        Returns:
            summary dict: runs with per-folder counts, totals, submaps in test/val boxes, seconds.
        """
        t_start = time.perf_counter()
        root, image_root = Path(root).absolute(), Path(image_root).absolute()
        manifest_path = root / MANIFEST
        identity = {"config": self.config_dict(), "image_root": str(image_root)}
        replaced: list[Path] = []
        if manifest_path.exists():
            old = json.loads(manifest_path.read_text())
            same = {"config": old.get("config"), "image_root": old.get("image_root")} == identity
            if same and _is_complete(old["summary"], root, image_root):
                return {**old["summary"], "reused": True, "seconds": round(time.perf_counter() - t_start, 3)}
            if not same:
                if not overwrite:
                    raise FileExistsError(
                        f"{manifest_path} describes a synthetic dataset with another config or image root; "
                        "pass overwrite=True to replace it or choose another root"
                    )
                for r in old["summary"]["runs"]:
                    replaced += [root / "oxford" / r["name"], Path(old["image_root"]) / r["name"]]
            manifest_path.unlink()
        plans = _plans(_config_key(self))
        keep_runs = {p.name for p in plans}
        for folder in replaced:  # runs of the replaced dataset that this config does not produce
            if folder.name not in keep_runs:
                shutil.rmtree(folder, ignore_errors=True)
        folders: list[tuple[Path, set[str]]] = []
        for p in plans:
            run_dir = root / "oxford" / p.name
            write_locations_csv(run_dir / TRAIN_CSV, Locations(p.train_ts, p.train_pos[:, 0], p.train_pos[:, 1]))
            write_locations_csv(run_dir / EVAL_CSV, Locations(p.eval_ts, p.eval_pos[:, 0], p.eval_pos[:, 1]))
            if self.write_poses:
                write_poses_csv(run_dir / POSES_CSV, self._true_poses(p))
            folders += [
                (run_dir / TRAIN_FOLDER, {f"{t}.bin" for t in p.train_ts}),
                (run_dir / EVAL_FOLDER, {f"{t}.bin" for t in p.eval_ts}),
                (image_root / p.name, {f"{t}.png" for t in p.image_ts}),
            ]
        for folder, keep in folders:
            _remove_stale(folder, keep)
        tasks = self._tasks(plans)
        total = sum(n for _, n in tasks)
        key = _config_key(self)
        bar = tqdm(total=total, desc="synthetic town", unit="file", disable=not progress)
        distinct: list[int] = []  # distinct points of every written submap
        if self.workers <= 1:
            for task, _ in tasks:
                written, counts = _run_task(key, task, str(root), str(image_root))
                bar.update(written)
                distinct += counts
        else:
            with _WorkerPool(self.workers) as pool:
                futures = [pool.submit(_run_task, key, task, str(root), str(image_root)) for task, _ in tasks]
                for fut in as_completed(futures):
                    written, counts = fut.result()
                    bar.update(written)
                    distinct += counts
        bar.close()
        summary = self._summary(plans, root, image_root)
        summary["submap_points"] = density_summary(distinct, self.num_points)
        summary["seconds"] = round(time.perf_counter() - t_start, 3)
        manifest = {
            "generator": "minklocpp.data.synthetic",
            "version": MANIFEST_VERSION,
            **identity,
            "complete": True,
            "summary": summary,
        }
        atomic_write_text(manifest_path, json.dumps(manifest, indent=1))
        if progress:
            tqdm.write(
                f"synthetic town: {summary['num_runs']} runs, {summary['training_submaps']} training / "
                f"{summary['evaluation_submaps']} evaluation submaps, {summary['images']} images, "
                f"{summary['queries_in_test_boxes']} queries in test boxes, {summary['seconds']:.1f} s; "
                + density_line(summary["submap_points"]),
                file=sys.stderr,
            )
        return summary

    def _true_poses(self, plan: RunPlan) -> Poses:
        """The true poses of the evaluation submaps of one traversal: northing, easting, heading (radians,
        counter-clockwise from east), at the submap centres (the recorded positions add the GPS error)."""
        xy, heading = plan.trajectory.pose(plan.eval_s)
        return Poses(
            plan.eval_ts,
            xy[:, 1] + self.town.origin_northing,
            xy[:, 0] + self.town.origin_easting,
            np.angle(np.exp(1j * heading)),
        )

    def _tasks(self, plans: list[RunPlan]) -> list[tuple[tuple, int]]:
        """Work items ``((kind, run, lo, hi), files)``, run by run: LiDAR chunks of ~400 m of route
        (submap centres in [lo, hi) metres) and camera chunks of ~150 frames (indices [lo, hi))."""
        tasks = []
        for p in plans:
            length = p.trajectory.length
            edges = np.linspace(0.0, length, max(1, int(round(length / 400.0))) + 1)
            edges[-1] = np.inf
            for lo, hi in zip(edges[:-1], edges[1:]):
                n = int(((p.train_s >= lo) & (p.train_s < hi)).sum() + ((p.eval_s >= lo) & (p.eval_s < hi)).sum())
                tasks.append((("lidar", p.index, float(lo), float(hi)), n))
            n_img = p.image_ts.size
            step = max(1, int(math.ceil(n_img / max(1, round(n_img / 150)))))
            for i0 in range(0, n_img, step):
                tasks.append((("camera", p.index, i0, min(i0 + step, n_img)), min(i0 + step, n_img) - i0))
        return tasks

    def _summary(self, plans: list[RunPlan], root: Path, image_root: Path) -> dict:
        runs = []
        dense_run = self.reference_run if self.reference_spacing_m is not None else None
        for p in plans:
            tr_test = in_boxes(p.train_pos[:, 0], p.train_pos[:, 1], self.test_regions)
            tr_val = in_boxes(p.train_pos[:, 0], p.train_pos[:, 1], self.val_regions)
            ev_test = in_boxes(p.eval_pos[:, 0], p.eval_pos[:, 1], self.test_regions)
            ev_val = in_boxes(p.eval_pos[:, 0], p.eval_pos[:, 1], self.val_regions)
            runs.append(
                {
                    "name": p.name,
                    "condition": p.condition,
                    TRAIN_FOLDER: int(p.train_ts.size),
                    EVAL_FOLDER: int(p.eval_ts.size),
                    "images": int(p.image_ts.size),
                    **({"poses": POSES_CSV} if self.write_poses else {}),
                    "training_submaps_in_test_boxes": int(tr_test.sum()),
                    "training_submaps_in_val_boxes": int(tr_val.sum()),
                    "evaluation_submaps_in_test_boxes": int(ev_test.sum()),
                    "evaluation_submaps_in_val_boxes": int(ev_val.sum()),
                    **({"reference": True} if dense_run == p.index else {}),
                    **({"reverse": True} if p.index in self.reverse_runs else {}),
                }
            )
        return {
            "root": str(root),
            "image_root": str(image_root),
            "num_runs": len(plans),
            "route_length_m": round(float(plans[0].trajectory.length), 1),
            "runs": runs,
            "training_submaps": sum(r[TRAIN_FOLDER] for r in runs),
            "evaluation_submaps": sum(r[EVAL_FOLDER] for r in runs),
            "images": sum(r["images"] for r in runs),
            "queries_in_test_boxes": sum(r["evaluation_submaps_in_test_boxes"] for r in runs),
            "training_submaps_in_training_area": sum(
                r[TRAIN_FOLDER] - r["training_submaps_in_test_boxes"] - r["training_submaps_in_val_boxes"] for r in runs
            ),
            "reused": False,
        }


# ---------------------------------------------------------------------- plans (cheap, no geometry)


@dataclass(frozen=True)
class RunPlan:
    """What one traversal writes.

    Attributes:
        index, name ('YYYY-MM-DD-HH-MM-SS'), condition.
        trajectory: the drive.
        train_s, eval_s: (n,) run distances of the submap centres; train_ts, eval_ts: (n,) int64 timestamps (µs).
        train_pos, eval_pos: (n, 2) float64 recorded [northing, easting] (GPS error included).
        image_s: (m,) run distances of the camera frames; image_ts: (m,) int64 timestamps.
        occupancy: fraction of parking slots taken.
    """

    index: int
    name: str
    condition: str
    trajectory: Trajectory
    train_s: np.ndarray
    train_ts: np.ndarray
    train_pos: np.ndarray
    eval_s: np.ndarray
    eval_ts: np.ndarray
    eval_pos: np.ndarray
    image_s: np.ndarray
    image_ts: np.ndarray
    occupancy: float


# version of the mural layout; bump it when the murals an image_shortcut config paints change
MURALS_VERSION = 2


# TownConfig knobs added after the standard town was generated, at the values it was generated with (as JSON data)
_TOWN_DEFAULTS = {"gap_tree_prob": 0.5, "gap_fill_weights": None, "tower_floors": [2, 5]}


def _identity(config: dict) -> dict:
    """A generator config (as JSON data, e.g. from a manifest) without the keys that do not change the
    output: ``workers``, the shortcut's settings when the shortcut is off, and the seasons variant's keys at
    their defaults (so the standard town's identity, and its manifest, are those of before). (With the shortcut on,
    :meth:`SyntheticTownGenerator.config_dict` records ``murals_version``, so a dataset painted by an
    older mural layout, whose manifest lacks it or has another, is not taken for this one's.)"""
    d = dict(config)
    d.pop("workers", None)
    if d.get("reference_spacing_m") is None:  # the seasons variant's keys, absent from the standard town's identity
        d.pop("reference_spacing_m", None)
        d.pop("reference_run", None)
    if not d.get("write_poses"):
        d.pop("write_poses", None)
    if not d.get("reverse_runs"):  # the reverse traversals' key, absent from the standard town's identity
        d.pop("reverse_runs", None)
    if not d.get("distinct_points"):  # the dense variants' refill, absent from the standard town's identity
        d.pop("distinct_points", None)
    if isinstance(d.get("town"), dict):  # the town character's knobs at the standard town's values
        d["town"] = {k: v for k, v in d["town"].items() if k not in _TOWN_DEFAULTS or v != _TOWN_DEFAULTS[k]}
    if not d.get("image_shortcut"):
        d.pop("shortcut_margin_m", None)
        d.pop("murals_version", None)
    return d


def _config_key(gen: SyntheticTownGenerator) -> str:
    return json.dumps(gen.config_dict(), sort_keys=True)


@functools.lru_cache(maxsize=4)
def _from_key(key: str) -> SyntheticTownGenerator:
    fields = {k: v for k, v in json.loads(key).items() if k != "murals_version"}
    return SyntheticTownGenerator(**fields, workers=0)


@functools.lru_cache(maxsize=4)
def _centreline(key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    gen = _from_key(key)
    route, _, _ = route_polygon(gen.town)
    pts, tan = centreline(route, gen.trajectory.corner_radius_m, gen.trajectory.sample_m)
    return pts, tan, route


@functools.lru_cache(maxsize=4)
def _plans(key: str) -> list[RunPlan]:
    gen = _from_key(key)
    pts, tan, route = _centreline(key)
    date_rng = np.random.default_rng([gen.seed, 0])
    day = datetime.strptime(gen.first_date, "%Y-%m-%d").replace(tzinfo=timezone.utc)
    half = gen.submap_length_m / 2
    plans = []
    for i, cond_name in enumerate(gen.conditions):
        cond = CONDITIONS[cond_name]
        if i > 0:
            day += timedelta(days=int(date_rng.integers(5, 41)))
        start = day + timedelta(
            hours=int(date_rng.integers(cond.hours[0], cond.hours[1] + 1)),
            minutes=int(date_rng.integers(60)),
            seconds=int(date_rng.integers(60)),
        )
        t0_us = start.timestamp() * 1e6
        rng = np.random.default_rng([gen.seed, 1, i])
        if i in gen.reverse_runs:  # the loop the other way round: the lane left of travel is the street's other side
            traj = make_trajectory(pts[::-1].copy(), -tan[::-1], route, gen.trajectory, rng, t0_us)
        else:
            traj = make_trajectory(pts, tan, route, gen.trajectory, rng, t0_us)
        L = traj.length
        train_s = np.arange(half, L - half + 1e-9, gen.train_spacing_m)
        dense = gen.reference_spacing_m is not None and i == gen.reference_run
        spacing = gen.reference_spacing_m if dense else gen.eval_spacing_m
        eval_s = np.arange(half + gen.train_spacing_m / 2, L - half + 1e-9, spacing)
        dt = 1e6 / gen.camera.frame_rate_hz
        image_t = traj.t_us[0] + rng.uniform(0.0, dt) + dt * np.arange(int((traj.t_us[-1] - traj.t_us[0]) // dt))
        image_s = traj.s_at_time(image_t)
        train_ts, eval_ts, image_ts = _unique_timestamps(
            [np.round(traj.time_us(train_s)), np.round(traj.time_us(eval_s)), np.round(image_t)]
        )

        def northing_easting(s: np.ndarray) -> np.ndarray:
            xy = traj.recorded(s)
            return np.stack([xy[:, 1] + gen.town.origin_northing, xy[:, 0] + gen.town.origin_easting], axis=1)

        plans.append(
            RunPlan(
                index=i,
                name=start.strftime("%Y-%m-%d-%H-%M-%S"),
                condition=cond_name,
                trajectory=traj,
                train_s=train_s,
                train_ts=train_ts,
                train_pos=northing_easting(train_s),
                eval_s=eval_s,
                eval_ts=eval_ts,
                eval_pos=northing_easting(eval_s),
                image_s=image_s,
                image_ts=image_ts,
                occupancy=float(rng.uniform(*gen.occupancy)),
            )
        )
    return plans


def _unique_timestamps(groups: list[np.ndarray]) -> list[np.ndarray]:
    """Round to int64 microseconds and nudge collisions by +1 µs (in group order) so all are distinct."""
    taken: set[int] = set()
    out = []
    for g in groups:
        vals = []
        for t in g.astype(np.int64):
            t = int(t)
            while t in taken:
                t += 1
            taken.add(t)
            vals.append(t)
        out.append(np.array(vals, dtype=np.int64))
    return out


# ---------------------------------------------------------------------- scenes and work (in workers)


@functools.lru_cache(maxsize=2)
def _town(key: str) -> tuple[Town, object]:
    gen = _from_key(key)
    town = Town.build(gen.town, np.random.default_rng([gen.seed, 2]))
    if gen.image_shortcut:
        held_out = to_local(gen.test_regions + gen.val_regions, gen.town.origin_northing, gen.town.origin_easting)
        murals = place_murals(
            town, _centreline(key)[0], held_out, gen.shortcut_margin_m, np.random.default_rng([gen.seed, 3])
        )
    else:
        murals = no_murals(town.prims.num_segments + town.prims.num_circles)
    return town, murals


@functools.lru_cache(maxsize=16)
def _run_scene(key: str, run: int) -> RunScene:
    gen = _from_key(key)
    town, murals = _town(key)
    plan = _plans(key)[run]
    cars = sample_cars(town, np.random.default_rng([gen.seed, 4, run]), plan.occupancy)
    return RunScene.assemble(town, cars, murals, window_seed=gen.seed * 1000 + run)


def _run_task(key: str, task: tuple, root: str, image_root: str) -> tuple[int, list[int]]:
    """Do one work item; returns the number of files written and the distinct points of each submap written."""
    gen = _from_key(key)
    kind, run = task[0], task[1]
    plan = _plans(key)[run]
    scene = _run_scene(key, run)
    cond = CONDITIONS[plan.condition]
    if kind == "lidar":
        lo, hi = task[2], task[3]
        pre = SubmapPreprocessor(num_points=gen.num_points, ground_removal=True, ground_height=gen.ground_height_m)
        cache = ScanCache(scene, plan.trajectory, cond, gen.lidar, [gen.seed, 6, run])
        run_dir = Path(root) / "oxford" / plan.name
        items = [(s, 0, j) for j, s in enumerate(plan.train_s) if lo <= s < hi]
        items += [(s, 1, j) for j, s in enumerate(plan.eval_s) if lo <= s < hi]
        items.sort()
        counts = []
        for s, which, j in items:
            raw = cache.submap(float(s), gen.submap_length_m)
            cloud = make_submap(pre, raw, np.random.default_rng([gen.seed, 7, run, which, j]), gen.distinct_points)
            ts = plan.train_ts[j] if which == 0 else plan.eval_ts[j]
            write_cloud_bin(run_dir / (TRAIN_FOLDER if which == 0 else EVAL_FOLDER) / f"{ts}.bin", cloud)
            counts.append(count_distinct(cloud))
            cache.drop_before(float(s) - gen.submap_length_m)
        return len(items), counts
    i0, i1 = task[2], task[3]
    sky_phase = np.random.default_rng([gen.seed, 5, run]).uniform(0, 2 * np.pi, 3)
    xy, hd = plan.trajectory.pose(plan.image_s[i0:i1])
    out = Path(image_root) / plan.name
    for b0 in range(0, i1 - i0, _FRAMES_PER_BATCH):
        b1 = min(b0 + _FRAMES_PER_BATCH, i1 - i0)
        rngs = [np.random.default_rng([gen.seed, 8, run, i0 + k]) for k in range(b0, b1)]
        imgs = render_frames(scene, xy[b0:b1], hd[b0:b1], cond, rngs, gen.camera, sky_phase)
        for k in range(b0, b1):
            write_image(out / f"{plan.image_ts[i0 + k]}.png", imgs[k - b0])
    return i1 - i0, []


# ---------------------------------------------------------------------- the worker pool

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _worker_init(parent_pid: int) -> None:
    """Runs first in every worker: the worker dies with its parent and leaves Ctrl-C to it.

    On Linux the kernel sends the worker SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)``), however it
    dies (SIGKILL included); a parent that died before this line ran is caught by the ``getppid`` check. SIGINT
    (Ctrl-C reaches the whole process group) is ignored here: the parent stops the pool on it."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl in this libc: the parent's handlers still stop the pool
            pass
    if os.getppid() != parent_pid:
        os._exit(1)


class _Terminated(SystemExit):
    """SIGTERM (or SIGHUP) reached the generating process; the exit status is 128 + the signal number."""


class _WorkerPool:
    """A spawn-context process pool whose workers never outlive :meth:`SyntheticTownGenerator.generate`.

    While it is open, SIGTERM and SIGHUP raise :class:`_Terminated` in the main thread (SIGINT raises
    KeyboardInterrupt as usual); any exception leaving the ``with`` block terminates the workers (SIGTERM,
    then SIGKILL after 5 s) and waits for them before it propagates. The parent's death (even SIGKILL, where
    no handler runs) is covered by the workers' ``PR_SET_PDEATHSIG``. A worker stopped mid-file leaves no
    half-written file: every file is written atomically (``minklocpp.io.atomic_write``)."""

    _SIGNALS = ("SIGTERM", "SIGHUP")

    def __init__(self, workers: int) -> None:
        self.executor = ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_init,
            initargs=(os.getpid(),),
        )
        self._previous: dict[int, object] = {}

    def submit(self, fn, *args):  # noqa: ANN001, ANN201 - ProcessPoolExecutor.submit
        return self.executor.submit(fn, *args)

    def __enter__(self) -> "_WorkerPool":
        if threading.current_thread() is threading.main_thread():
            for name in self._SIGNALS:
                sig = getattr(signal, name, None)
                if sig is not None:
                    self._previous[sig] = signal.signal(sig, self._on_signal)
        return self

    @staticmethod
    def _on_signal(signum: int, frame: object) -> None:
        raise _Terminated(128 + signum)

    def __exit__(self, exc_type, exc, tb) -> None:  # noqa: ANN001
        try:
            if exc_type is None:
                self.executor.shutdown(wait=True)
            else:
                self.terminate()
        finally:
            for sig, handler in self._previous.items():
                signal.signal(sig, handler)

    def terminate(self, grace_s: float = 5.0) -> None:
        """Stop every worker now (queued work is dropped) and wait until they are gone."""
        procs = list((getattr(self.executor, "_processes", None) or {}).values())
        self.executor.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        deadline = time.monotonic() + grace_s
        for p in procs:
            p.join(max(0.0, deadline - time.monotonic()))
            if p.is_alive():
                p.kill()
                p.join()


# ---------------------------------------------------------------------- helpers

_TS_FILE = re.compile(r"^\d{16}\.(bin|png)$")
# what a writer killed mid-file leaves: the temporary name of minklocpp.io.atomic_write
_TS_TMP = re.compile(r"^\.\d{16}\.(bin|png)\.\d+\.[0-9a-f]+\.tmp$")


def _remove_stale(folder: Path, keep: set[str]) -> None:
    """Delete timestamp-named files in a generated folder that this config does not produce, and the
    temporary files of writers that were killed mid-file."""
    if folder.is_dir():
        for f in folder.iterdir():
            if (_TS_FILE.match(f.name) and f.name not in keep) or _TS_TMP.match(f.name):
                f.unlink()


def _is_complete(summary: dict, root: Path, image_root: Path) -> bool:
    """Every generated folder holds the file count the manifest promises."""

    def count(p: Path, suffix: str) -> int:
        return sum(1 for f in p.iterdir() if f.suffix == suffix) if p.is_dir() else -1

    for r in summary["runs"]:
        run_dir = root / "oxford" / r["name"]
        if (
            count(run_dir / TRAIN_FOLDER, ".bin") != r[TRAIN_FOLDER]
            or count(run_dir / EVAL_FOLDER, ".bin") != r[EVAL_FOLDER]
            or count(image_root / r["name"], ".png") != r["images"]
            or not (run_dir / TRAIN_CSV).is_file()
            or not (run_dir / EVAL_CSV).is_file()
            or (r.get("poses") and not (run_dir / POSES_CSV).is_file())
        ):
            return False
    return True


def _plain(value, like):
    """Hydra/OmegaConf containers -> plain Python, tuples where the default is a tuple."""
    if isinstance(value, Mapping):
        return {k: _plain(v, None) for k, v in value.items()}
    if isinstance(value, Sequence) and not isinstance(value, str):
        items = [_plain(v, None) for v in value]
        return tuple(items) if isinstance(like, tuple) else items
    return value


def _as_dataclass(cls: type, value):
    """A nested config given as a dataclass instance or a mapping (e.g. from Hydra) -> ``cls`` instance."""
    if isinstance(value, cls):
        obj = value
    elif isinstance(value, Mapping):
        obj = cls(**{k: v for k, v in value.items() if k != "_target_"})
    else:
        raise TypeError(f"expected {cls.__name__} or a mapping, got {type(value).__name__}")
    for f in dataclasses.fields(obj):
        default = (
            f.default
            if f.default is not dataclasses.MISSING
            else (f.default_factory() if f.default_factory is not dataclasses.MISSING else None)
        )
        setattr(obj, f.name, _plain(getattr(obj, f.name), default))
    return obj
