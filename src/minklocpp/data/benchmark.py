"""Benchmarks in the PointNetVLAD layout: from raw submaps to tuples, evaluation sets and the
lidar->image index (what ``src/prepare.py`` runs).

A benchmark object knows where its raw files are, how to build the prepared files, and returns
their paths as :class:`PreparedFiles`; the data module only ever reads :class:`PreparedFiles`.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Protocol, Sequence

import numpy as np
from omegaconf import DictConfig, ListConfig, OmegaConf

from minklocpp.data.formats import DataFormatError, Locations, read_locations_csv, write_pickle
from minklocpp.data.tuples import build_evaluation_sets, build_training_tuples

log = logging.getLogger(__name__)

MANIFEST = "minklocpp_prepared.json"


@dataclass(frozen=True)
class EvalSetFiles:
    """The two pickles of one evaluation set (PointNetVLAD format)."""

    database: str
    query: str


@dataclass(frozen=True)
class PreparedFiles:
    """Everything the data module reads. Paths are absolute.

    Attributes:
        cloud_root: the folder that tuple/eval ``rel_path`` entries are relative to.
        image_root: the folder that ``image_pattern`` is relative to, or None (no images).
        image_pattern: ``str.format`` pattern with fields ``run`` and ``timestamp``.
        lidar2image: the lidar->image index pickle, or None.
        train_tuples, val_tuples: tuple pickles, or None (evaluation-only benchmarks).
        eval_sets: name -> pickles; ``test`` is the test set, ``val`` the validation retrieval set.
    """

    cloud_root: str
    image_root: str | None
    image_pattern: str
    lidar2image: str | None
    train_tuples: str | None
    val_tuples: str | None
    eval_sets: dict[str, EvalSetFiles] = field(default_factory=dict)


class Benchmark(Protocol):
    """What the data module and ``prepare.py``/``validate.py`` need from a dataset."""

    def files(self) -> PreparedFiles: ...

    def is_prepared(self) -> bool: ...

    def prepare(self, force: bool = False, progress: bool = True) -> dict: ...


def _select(rel: list[str], pos: np.ndarray, mask: np.ndarray) -> tuple[list[str], np.ndarray]:
    """The (rel_paths, positions) of the elements where ``mask`` is True."""
    return [rel[i] for i in np.flatnonzero(mask)], pos[mask]


def _plain(value: object) -> object:
    """OmegaConf containers (from Hydra) -> plain lists / dicts."""
    if isinstance(value, (ListConfig, DictConfig)):
        return OmegaConf.to_container(value, resolve=True)
    return value


def in_regions(positions: np.ndarray, regions: Sequence[Sequence[float]]) -> np.ndarray:
    """(N,) bool: position strictly inside any square region ``[northing, easting, half_size]``
    (the PointNetVLAD ``check_in_test_set`` rule)."""
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    inside = np.zeros(positions.shape[0], dtype=bool)
    for n, e, h in regions:
        inside |= (np.abs(positions[:, 0] - n) < h) & (np.abs(positions[:, 1] - e) < h)
    return inside


def auto_val_region(positions: np.ndarray, test_regions: Sequence[Sequence[float]], half_size: float) -> list[float]:
    """A validation square inside the training area, chosen from the data alone.

    Among the given training-area positions whose square (side ``2 * half_size``) does not touch
    any test square, take the one whose square contains the most positions (a well-covered,
    typical stretch of the route). Deterministic.
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    ok = np.ones(positions.shape[0], dtype=bool)
    for n, e, h in test_regions:
        ok &= np.maximum(np.abs(positions[:, 0] - n), np.abs(positions[:, 1] - e)) >= half_size + h
    if not ok.any():
        raise ValueError("no training-area position is far enough from the test regions for an automatic validation region; set val_regions")
    cand = positions[ok]
    cheb = np.maximum(np.abs(cand[:, None, 0] - positions[None, :, 0]), np.abs(cand[:, None, 1] - positions[None, :, 1]))
    counts = (cheb < half_size).sum(axis=1)
    best = cand[int(np.argmax(counts))]
    return [float(best[0]), float(best[1]), float(half_size)]


def nearest_in_time(lidar_ts: np.ndarray, image_ts: np.ndarray, k: int) -> np.ndarray:
    """(N, min(k, M)) image timestamps closest in time to each lidar timestamp, ordered by |dt|
    (ties: the earlier image first)."""
    image_ts = np.unique(np.asarray(image_ts, dtype=np.int64))
    lidar_ts = np.asarray(lidar_ts, dtype=np.int64).reshape(-1)
    k = min(int(k), image_ts.shape[0])
    # the k nearest of a sorted list always lie in the window [pos - k, pos + k)
    cand = np.searchsorted(image_ts, lidar_ts)[:, None] + np.arange(-k, k)[None, :]
    valid = (cand >= 0) & (cand < image_ts.shape[0])
    ts = image_ts[np.clip(cand, 0, image_ts.shape[0] - 1)]
    dt = np.where(valid, np.abs(ts - lidar_ts[:, None]), np.iinfo(np.int64).max)
    order = np.lexsort((ts, dt), axis=1)[:, :k]
    return np.take_along_axis(ts, order, axis=1)


def list_runs(location_dir: Path) -> list[str]:
    """Sorted run folder names (the PointNetVLAD convention: ``sorted(os.listdir(...))``)."""
    if not location_dir.is_dir():
        raise DataFormatError(f"{location_dir}: dataset folder not found")
    return sorted(p.name for p in location_dir.iterdir() if p.is_dir())


def select_runs(all_runs: list[str], selection: Sequence[int | str] | None, drop_last: bool, key: str) -> list[str]:
    """Runs chosen by index into the sorted list or by name; None means all."""
    runs = list(all_runs[:-1] if drop_last else all_runs)
    if selection is None:
        return runs
    out = []
    for s in selection:
        if isinstance(s, int):
            if not -len(all_runs) <= s < len(all_runs):
                raise ValueError(f"{key}: run index {s} out of range, the dataset has {len(all_runs)} runs")
            out.append(all_runs[s])
        else:
            if s not in all_runs:
                raise ValueError(f"{key}: unknown run '{s}'; runs are {all_runs[:5]}{'...' if len(all_runs) > 5 else ''}")
            out.append(str(s))
    return out


@dataclass
class PNVBenchmark:
    """A benchmark in the PointNetVLAD ``benchmark_datasets`` layout (Oxford RobotCar, or the
    synthetic town written in the same layout). Defaults are the paper's.

    Args:
        root: the ``benchmark_datasets`` folder (holding ``<location>/<run>/...``).
        image_root: folder of ``<run>/<image_ts>.png`` images, or None for LiDAR only.
        prepared_dir: where the tuples, evaluation sets and manifest go (default: ``root``).
        index_path: the lidar->image index (default: ``<image_root>/lidar2image_ndx.pickle``).
        test_regions: squares ``[northing, easting, half_size]`` of the test area.
        val_regions: squares of the validation area, carved out of the training area; None picks
            one square of ``val_half_size`` automatically (:func:`auto_val_region`).
        train_runs / eval_runs: indices into the sorted run list or names; None = all runs.
        drop_last_train_run: PointNetVLAD trains on all runs but the last.
    """

    root: str
    image_root: str | None = None
    prepared_dir: str | None = None
    index_path: str | None = None
    location: str = "oxford"
    train_folder: str = "pointcloud_20m_10overlap"
    train_csv: str = "pointcloud_locations_20m_10overlap.csv"
    eval_folder: str = "pointcloud_20m"
    eval_csv: str = "pointcloud_locations_20m.csv"
    train_runs: list | None = None
    drop_last_train_run: bool = False
    eval_runs: list | None = None
    test_regions: list = field(default_factory=list)
    val_regions: list | None = None
    val_half_size: float = 150.0
    positive_radius: float = 10.0
    negative_radius: float = 50.0
    eval_radius: float = 25.0
    num_images: int = 20
    image_pattern: str = "{run}/{timestamp}.png"
    train_file: str = "training_queries_baseline.pickle"
    val_file: str = "val_queries_baseline.pickle"

    def __post_init__(self) -> None:
        for key in ("train_runs", "eval_runs", "test_regions", "val_regions"):
            setattr(self, key, _plain(getattr(self, key)))
        for key in ("positive_radius", "negative_radius", "eval_radius", "val_half_size"):
            if not float(getattr(self, key)) > 0:
                raise ValueError(f"data.benchmark.{key} must be > 0, got {getattr(self, key)}")
        if self.negative_radius < self.positive_radius:
            raise ValueError(
                f"data.benchmark.negative_radius ({self.negative_radius}) must be >= data.benchmark.positive_radius ({self.positive_radius})"
            )
        if int(self.num_images) < 1:
            raise ValueError(f"data.benchmark.num_images must be >= 1, got {self.num_images}")
        for key in ("test_regions", "val_regions"):
            regs = getattr(self, key)
            for r in regs or []:
                if len(r) != 3 or float(r[2]) <= 0:
                    raise ValueError(f"data.benchmark.{key}: each region is [northing, easting, half_size > 0], got {list(r)}")

    # ------------------------------------------------------------------ paths
    @property
    def _prepared(self) -> Path:
        return Path(self.prepared_dir or self.root)

    def _index_path(self) -> Path | None:
        if self.index_path:
            return Path(self.index_path)
        return Path(self.image_root) / "lidar2image_ndx.pickle" if self.image_root else None

    def files(self) -> PreparedFiles:
        p = self._prepared
        idx = self._index_path()
        loc = self.location
        return PreparedFiles(
            cloud_root=str(Path(self.root).resolve()),
            image_root=str(Path(self.image_root).resolve()) if self.image_root else None,
            image_pattern=self.image_pattern,
            lidar2image=str(idx.resolve()) if idx else None,
            train_tuples=str((p / self.train_file).resolve()),
            val_tuples=str((p / self.val_file).resolve()),
            eval_sets={
                "test": EvalSetFiles(str((p / f"{loc}_evaluation_database.pickle").resolve()), str((p / f"{loc}_evaluation_query.pickle").resolve())),
                "val": EvalSetFiles(str((p / f"{loc}_val_evaluation_database.pickle").resolve()), str((p / f"{loc}_val_evaluation_query.pickle").resolve())),
            },
        )

    def is_prepared(self) -> bool:
        m = self._prepared / MANIFEST
        if not m.is_file():
            return False
        try:
            return json.loads(m.read_text()).get("spec") == self._spec()
        except (OSError, json.JSONDecodeError):
            return False

    def _spec(self) -> dict:
        d = asdict(self)
        d.pop("prepared_dir")
        for k in ("root", "image_root", "index_path"):
            d[k] = str(Path(d[k]).resolve()) if d[k] else None
        return json.loads(json.dumps(d))

    # ------------------------------------------------------------------ building
    def _read_run(self, run: str, folder: str, csv: str) -> tuple[list[str], Locations]:
        loc = read_locations_csv(Path(self.root) / self.location / run / csv)
        rel = [f"{self.location}/{run}/{folder}/{int(t)}.bin" for t in loc.timestamps]
        return rel, loc

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        """Build tuples, evaluation sets and (if images are configured) the lidar->image index.

        Files are written atomically and the manifest last, so an interrupted run is rebuilt."""
        if self.is_prepared() and not force:
            return json.loads((self._prepared / MANIFEST).read_text())["summary"]
        t0 = time.perf_counter()
        all_runs = list_runs(Path(self.root) / self.location)
        if not all_runs:
            raise DataFormatError(f"{Path(self.root) / self.location}: no run folders")
        train_runs = select_runs(all_runs, self.train_runs, self.drop_last_train_run, "data.benchmark.train_runs")
        eval_runs = select_runs(all_runs, self.eval_runs, False, "data.benchmark.eval_runs")

        # training area: train folder of the training runs, minus test (and validation) squares
        rel_all, ts_all, pos_all, run_all = [], [], [], []
        for run in train_runs:
            rel, loc = self._read_run(run, self.train_folder, self.train_csv)
            rel_all += rel
            ts_all.append(loc.timestamps)
            pos_all.append(loc.positions)
            run_all += [run] * len(rel)
        ts_all = np.concatenate(ts_all) if ts_all else np.zeros(0, np.int64)
        pos_all = np.concatenate(pos_all) if pos_all else np.zeros((0, 2))
        in_test = in_regions(pos_all, self.test_regions)
        val_regions = self.val_regions
        if val_regions is None:
            first = np.asarray([r == train_runs[0] for r in run_all]) & ~in_test
            val_regions = [auto_val_region(pos_all[first], self.test_regions, self.val_half_size)]
            log.info("automatic validation region: %s", val_regions[0])
        in_val = in_regions(pos_all, val_regions) & ~in_test
        train_mask = ~in_test & ~in_val
        summary: dict = {"runs": len(all_runs), "train_runs": len(train_runs), "eval_runs": len(eval_runs), "val_regions": val_regions}
        out = self.files()
        for name, mask, path in (("train", train_mask, out.train_tuples), ("val", in_val, out.val_tuples)):
            idx = np.flatnonzero(mask)
            if idx.size == 0:
                raise ValueError(f"data.benchmark: the {name} area holds no submaps; check test_regions / val_regions")
            tuples = build_training_tuples([rel_all[i] for i in idx], ts_all[idx], pos_all[idx], self.positive_radius, self.negative_radius)
            write_pickle(path, tuples)
            n_pos = np.asarray([t.positives.size for t in tuples.values()])
            summary[f"{name}_tuples"] = int(idx.size)
            summary[f"{name}_without_positives"] = int((n_pos == 0).sum())

        # evaluation sets on the evaluation folder
        lidar_ts_by_run: dict[str, list[np.ndarray]] = {}
        for r, t in zip(run_all, ts_all):
            lidar_ts_by_run.setdefault(r, []).append(np.asarray([t]))
        test_db, test_q, val_db, val_q = [], [], [], []
        for run in eval_runs:
            rel, loc = self._read_run(run, self.eval_folder, self.eval_csv)
            pos = loc.positions
            t_in = in_regions(pos, self.test_regions)
            v_in = in_regions(pos, val_regions) & ~t_in
            test_db.append((rel, pos))
            test_q.append(_select(rel, pos, t_in))
            val_db.append(_select(rel, pos, ~t_in))
            val_q.append(_select(rel, pos, v_in))
            lidar_ts_by_run.setdefault(run, []).append(loc.timestamps)
        for name, db, q in (("test", test_db, test_q), ("val", val_db, val_q)):
            db_sets, q_sets = build_evaluation_sets(db, q, self.eval_radius)
            files = out.eval_sets[name]
            write_pickle(files.database, db_sets)
            write_pickle(files.query, q_sets)
            n_eval = sum(1 for n, s in enumerate(q_sets) for e in s.values() if any(e[m] for m in range(len(q_sets)) if m != n))
            summary[f"{name}_database"] = sum(len(s) for s in db_sets)
            summary[f"{name}_queries"] = sum(len(s) for s in q_sets)
            summary[f"{name}_queries_with_positives"] = n_eval
            if n_eval == 0:
                raise ValueError(f"data.benchmark: the {name} evaluation set has no query with a true neighbour within {self.eval_radius} m")

        if self.image_root:
            summary["lidar2image"] = self._build_lidar2image({r: np.unique(np.concatenate(v)) for r, v in lidar_ts_by_run.items()})
        summary["seconds"] = round(time.perf_counter() - t0, 2)
        self._prepared.mkdir(parents=True, exist_ok=True)
        manifest = {"spec": self._spec(), "summary": summary}
        tmp = self._prepared / (MANIFEST + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps(manifest, indent=2))
        os.replace(tmp, self._prepared / MANIFEST)
        return summary

    def _build_lidar2image(self, lidar_ts_by_run: dict[str, np.ndarray]) -> dict:
        """The k closest images in time, within the same run (RobotCar runs never overlap in time)."""
        index: dict[int, list[int]] = {}
        missing_runs = []
        for run, lts in lidar_ts_by_run.items():
            folder = Path(self.image_root) / run
            img_ts = np.asarray(sorted(int(p.stem) for p in folder.glob("*.png") if p.stem.isdigit()), dtype=np.int64) if folder.is_dir() else np.zeros(0, np.int64)
            if img_ts.size == 0:
                missing_runs.append(run)
                continue
            near = nearest_in_time(lts, img_ts, self.num_images)
            for t, row in zip(lts, near):
                index[int(t)] = [int(x) for x in row]
        if missing_runs:
            raise DataFormatError(f"{self.image_root}: no <image_ts>.png images for runs {missing_runs[:3]}{'...' if len(missing_runs) > 3 else ''}")
        path = self._index_path()
        write_pickle(path, index)
        max_dt = max((abs(v[0] - k) for k, v in index.items()), default=0)
        return {"path": str(path), "lidar_timestamps": len(index), "max_closest_dt_ms": max_dt / 1000.0}


@dataclass
class SyntheticBenchmark:
    """The embedded default: the synthetic town generator, then the same PointNetVLAD preparation.

    ``generator`` is a :class:`minklocpp.data.synthetic.SyntheticTownGenerator`; its manifest
    ``synthetic.json`` (written last) tells whether a complete dataset for this config exists.
    """

    generator: object
    benchmark: PNVBenchmark

    def files(self) -> PreparedFiles:
        return self.benchmark.files()

    def _generated(self) -> bool:
        return bool(self.generator.is_complete(self.benchmark.root, self.benchmark.image_root))

    def is_prepared(self) -> bool:
        return self._generated() and self.benchmark.is_prepared()

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        """Generate the dataset if this config's is not there (``force`` regenerates), then prepare it."""
        summary = {}
        if force or not self._generated():
            try:
                summary["generated"] = self.generator.generate(self.benchmark.root, self.benchmark.image_root, progress=progress, overwrite=force)
            except FileExistsError as e:
                raise FileExistsError(
                    f"{e}. Regenerate with `python src/prepare.py data=synthetic force=true` (same overrides) or set data.root to another folder"
                ) from None
            force = True
        summary["prepared"] = self.benchmark.prepare(force=force, progress=progress)
        return summary


@dataclass
class ExistingPickles:
    """Tuples and evaluation sets that already exist (e.g. the authors' MinkLoc++ / PointNetVLAD
    pickles), used as they are; ``prepare`` only checks that they are there.

    Args:
        root: the folder the pickles' relative cloud paths start from (``benchmark_datasets``).
        train_tuples, val_tuples: tuple pickles (either format) or None.
        test_database, test_query: the test evaluation pickles.
        val_database, val_query: a validation evaluation set, or None (no retrieval validation).
    """

    root: str
    test_database: str
    test_query: str
    train_tuples: str | None = None
    val_tuples: str | None = None
    val_database: str | None = None
    val_query: str | None = None
    image_root: str | None = None
    index_path: str | None = None
    image_pattern: str = "{run}/{timestamp}.png"

    def files(self) -> PreparedFiles:
        res = lambda p: str(Path(p).resolve()) if p else None  # noqa: E731
        sets = {"test": EvalSetFiles(res(self.test_database), res(self.test_query))}
        if self.val_database and self.val_query:
            sets["val"] = EvalSetFiles(res(self.val_database), res(self.val_query))
        index = self.index_path or (str(Path(self.image_root) / "lidar2image_ndx.pickle") if self.image_root else None)
        return PreparedFiles(res(self.root), res(self.image_root), self.image_pattern, res(index), res(self.train_tuples), res(self.val_tuples), sets)

    def _all(self) -> list[str]:
        f = self.files()
        paths = [f.train_tuples, f.val_tuples, f.lidar2image] + [p for ev in f.eval_sets.values() for p in (ev.database, ev.query)]
        return [p for p in paths if p]

    def is_prepared(self) -> bool:
        return all(Path(p).is_file() for p in self._all())

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        missing = [p for p in self._all() if not Path(p).is_file()]
        if missing:
            raise FileNotFoundError(f"data.benchmark: these files do not exist: {missing}")
        return {"existing": self._all()}


@dataclass
class KittiBenchmark:
    """KITTI Odometry, evaluation only (the paper's generalisation test): one sequence, the first
    ``database_time`` seconds as the database, the rest as queries, true neighbours within
    ``positive_radius`` metres. Scans are preprocessed into the PointNetVLAD representation.

    Args:
        root: the KITTI odometry folder (``sequences/<seq>/velodyne``, ``image_2``, ``times.txt``; ``poses/<seq>.txt``).
        prepared_dir: where the preprocessed clouds, the index and the evaluation pickles go.
        num_workers: processes for the scan preprocessing.
    """

    root: str
    prepared_dir: str
    sequence: str = "00"
    database_time: float = 170.0
    positive_radius: float = 5.0
    min_displacement: float = 0.1
    num_points: int = 4096
    min_range: float = 2.0
    max_range: float = 50.0
    ground_removal: bool = True
    num_workers: int = 0
    require_images: bool = True
    seed: int = 0

    def __post_init__(self) -> None:
        for key in ("database_time", "positive_radius", "max_range"):
            if not float(getattr(self, key)) > 0:
                raise ValueError(f"data.benchmark.{key} must be > 0, got {getattr(self, key)}")
        if float(self.min_displacement) < 0:
            raise ValueError(f"data.benchmark.min_displacement must be >= 0, got {self.min_displacement}")

    def _seq(self) -> str:
        return f"{int(self.sequence):02d}" if str(self.sequence).isdigit() else str(self.sequence)

    def files(self) -> PreparedFiles:
        from minklocpp.data.kitti import KITTI_IMAGE_PATTERN

        out, seq = Path(self.prepared_dir).resolve(), self._seq()
        return PreparedFiles(
            cloud_root=str(out),
            image_root=str((Path(self.root) / "sequences").resolve()),
            image_pattern=KITTI_IMAGE_PATTERN,
            lidar2image=str(out / "kitti" / seq / "lidar2image_ndx.pickle"),
            train_tuples=None,
            val_tuples=None,
            eval_sets={"test": EvalSetFiles(str(out / f"kitti_{seq}_evaluation_database.pickle"), str(out / f"kitti_{seq}_evaluation_query.pickle"))},
        )

    def _spec(self) -> dict:
        d = asdict(self)
        d.pop("num_workers")
        d["root"] = str(Path(self.root).resolve())
        d.pop("prepared_dir")
        return d

    def is_prepared(self) -> bool:
        m = Path(self.prepared_dir) / MANIFEST
        try:
            return m.is_file() and json.loads(m.read_text()).get("spec") == self._spec()
        except (OSError, json.JSONDecodeError):
            return False

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        from minklocpp.data.kitti import prepare_kitti
        from minklocpp.data.preprocess import SubmapPreprocessor

        if self.is_prepared() and not force:
            return json.loads((Path(self.prepared_dir) / MANIFEST).read_text())["summary"]
        pre = SubmapPreprocessor(num_points=self.num_points, max_range=self.max_range, min_range=self.min_range, ground_removal=self.ground_removal)
        summary = prepare_kitti(self.root, self._seq(), self.prepared_dir, pre, self.database_time, self.positive_radius,
                                self.min_displacement, progress=progress, seed=self.seed, num_workers=self.num_workers,
                                require_images=self.require_images)
        summary = json.loads(json.dumps(summary, default=str))
        tmp = Path(self.prepared_dir) / (MANIFEST + f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"spec": self._spec(), "summary": summary}, indent=2))
        os.replace(tmp, Path(self.prepared_dir) / MANIFEST)
        return summary

    def validate_raw(self, report) -> None:  # noqa: ANN001 - a minklocpp.data.validate.Report
        """Poses, times and scans of the sequence."""
        from minklocpp.data.kitti import kitti_scan_path, read_kitti_sequence
        from minklocpp.data.formats import read_kitti_bin

        seq = self._seq()
        try:
            poses, times = read_kitti_sequence(self.root, seq)
        except (DataFormatError, OSError) as e:
            where, _, msg = str(e).partition(": ")
            report.error(where, msg or str(e))
            return
        report.checked["pose files"] += 1
        for f in range(times.shape[0]):
            path = kitti_scan_path(self.root, seq, f)
            report.checked["scans"] += 1
            if not path.is_file():
                report.error(path, "scan missing")
                continue
            try:
                pts = read_kitti_bin(path)
            except DataFormatError as e:
                report.error(path, str(e).split(": ", 1)[-1])
                continue
            if not np.isfinite(pts).all():
                report.error(path, "NaN or inf values")
