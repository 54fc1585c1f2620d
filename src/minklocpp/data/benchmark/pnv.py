"""A benchmark in the PointNetVLAD ``benchmark_datasets`` layout (Oxford RobotCar, or the synthetic town
written in the same layout): from raw submaps to tuples, evaluation sets and the lidar->image index."""

from __future__ import annotations

import hashlib
import json
import logging
import os
import pickle
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from minklocpp.arguments import number
from minklocpp.data.benchmark.base import (
    LIDAR2IMAGE,
    MANIFEST,
    MANIFEST_FORMAT,
    EvalSetFiles,
    PreparedFiles,
    SourceFileError,
    check_regions,
    plain,
    read_manifest,
)
from minklocpp.data.conditions import GENERATED_MANIFEST
from minklocpp.data.formats import DataFormatError, Locations, read_lidar2image_index, read_locations_csv
from minklocpp.data.tuples import TrainingTuple, build_evaluation_sets, build_training_tuples
from minklocpp.io import atomic_write_bytes, atomic_write_json, bytes_fingerprint, file_fingerprint

log = logging.getLogger(__name__)


def _select(rel: list[str], pos: np.ndarray, mask: np.ndarray) -> tuple[list[str], np.ndarray]:
    """The (rel_paths, positions) of the elements where ``mask`` is True."""
    return [rel[i] for i in np.flatnonzero(mask)], pos[mask]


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
        raise ValueError(
            "no training-area position is far enough from the test regions for an automatic validation region; set "
            "val_regions"
        )
    cand = positions[ok]
    cheb = np.maximum(
        np.abs(cand[:, None, 0] - positions[None, :, 0]), np.abs(cand[:, None, 1] - positions[None, :, 1])
    )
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
                raise ValueError(
                    f"{key}: unknown run '{s}'; runs are {all_runs[:5]}{'...' if len(all_runs) > 5 else ''}"
                )
            out.append(str(s))
    return out


@dataclass
class PreparedBuild:
    """What :meth:`PNVBenchmark.prepare` writes, computed and checked in memory first.

    Attributes:
        outputs: target path -> serialised bytes (tuples, evaluation sets, a built lidar->image index).
        tuples: ``train`` / ``val`` -> the tuples; eval_sets: ``test`` / ``val`` -> (database, query sets).
        lidar2image: the lidar->image index (built, or the existing one read), or None without images.
        index_is_source: the index is an existing file, used as it is (never rewritten).
        sources: the fingerprint of the source files the build read (paths relative to the dataset).
        summary: counts, as printed by ``prepare.py``.
    """

    outputs: dict[Path, bytes]
    tuples: dict[str, dict[int, TrainingTuple]]
    eval_sets: dict[str, tuple[list[dict], list[dict]]]
    lidar2image: dict[int, list[int]] | None
    index_is_source: bool
    sources: dict
    summary: dict


@dataclass
class PNVBenchmark:
    """A benchmark in the PointNetVLAD ``benchmark_datasets`` layout (Oxford RobotCar, or the
    synthetic town written in the same layout). Defaults are the paper's.

    Source files (``root``, ``image_root``, an existing ``lidar2image_ndx.pickle``) are only ever read.
    Everything derived goes to ``prepared_dir``, written after every check passed, each file atomically,
    the manifest ``minklocpp_prepared.json`` last; a file there that this suite did not write (one not
    in the manifest) is never overwritten (:class:`SourceFileError`). The manifest records the
    configuration and fingerprints of the source files by their path relative to the dataset (sizes and
    hashes), so a copied or moved dataset is recognised as prepared.

    Args:
        root: the ``benchmark_datasets`` folder (holding ``<location>/<run>/...``).
        image_root: folder of ``<run>/<image_ts>.png`` images, or None for LiDAR only.
        prepared_dir: where the tuples, evaluation sets, a built index and the manifest go
            (default: ``root``, for a dataset the suite generated itself; conf/data/oxford.yaml gives
            real data a folder of its own).
        index_path: the lidar->image index. Default: ``<image_root>/lidar2image_ndx.pickle`` if that file
            exists (the authors', used as it is), else ``<prepared_dir>/lidar2image_ndx.pickle``, built.
            An explicit path is used as it is if it exists and prepare did not write it, else built there.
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
    # set by SyntheticBenchmark: root is a dataset the suite generated (synthetic.json), so every file
    # prepare writes there is its own and is rebuilt, never used as a source
    generated: bool = False

    def __post_init__(self) -> None:
        for key in ("train_runs", "eval_runs", "test_regions", "val_regions"):
            setattr(self, key, plain(getattr(self, key)))
        for key in ("positive_radius", "negative_radius", "eval_radius", "val_half_size"):
            setattr(self, key, number(key, getattr(self, key), minimum=0, strict_min=True))
        if self.negative_radius < self.positive_radius:
            raise ValueError(
                f"negative_radius ({self.negative_radius}) must be >= positive_radius ({self.positive_radius})"
            )
        self.num_images = number("num_images", self.num_images, integer=True, minimum=1)
        for key in ("test_regions", "val_regions"):
            check_regions(key, getattr(self, key))

    # ------------------------------------------------------------------ paths
    @property
    def _prepared(self) -> Path:
        return Path(self.prepared_dir or self.root)

    def _read_manifest(self) -> dict | None:
        return read_manifest(self._prepared)

    def _owned(self, path: Path, manifest: dict | None) -> bool:
        """Whether ``path`` is a file an earlier ``prepare`` wrote (the manifest lists it), or lies in a
        dataset the suite generated itself."""
        if self.generated:
            root = os.path.normpath(Path(self.root).absolute())
            inside = os.path.normpath(path.absolute()).startswith(root + os.sep)
            if inside and (Path(root) / GENERATED_MANIFEST).is_file():
                return True
        if manifest is None:
            return False
        if manifest.get("format") == MANIFEST_FORMAT:
            names = set(manifest.get("outputs") or {}) | set(manifest.get("pending") or {})
        elif "spec" in manifest:
            # a manifest of the earlier layout: that code wrote these files into this folder
            loc = self.location
            names = {self.train_file, self.val_file} | {
                f"{loc}{v}_evaluation_{w}.pickle" for v in ("", "_val") for w in ("database", "query")
            }
        else:
            return False
        target = os.path.normpath(path.absolute())
        return any(os.path.normpath((self._prepared / n).absolute()) == target for n in names)

    def _index_file(self, manifest: dict | None = None) -> tuple[Path | None, bool]:
        """(the lidar->image index, whether it is an existing source file used as it is)."""
        if not self.image_root:
            return None, False
        manifest = self._read_manifest() if manifest is None else manifest
        cand = Path(self.index_path) if self.index_path else Path(self.image_root) / LIDAR2IMAGE
        if cand.is_file() and not self._owned(cand, manifest):
            return cand, True
        return (cand if self.index_path else self._prepared / LIDAR2IMAGE), False

    def files(self) -> PreparedFiles:
        p = self._prepared
        idx, _ = self._index_file()
        loc = self.location
        return PreparedFiles(
            cloud_root=str(Path(self.root).resolve()),
            image_root=str(Path(self.image_root).resolve()) if self.image_root else None,
            image_pattern=self.image_pattern,
            lidar2image=str(idx.resolve()) if idx else None,
            train_tuples=str((p / self.train_file).resolve()),
            val_tuples=str((p / self.val_file).resolve()),
            eval_sets={
                "test": EvalSetFiles(
                    str((p / f"{loc}_evaluation_database.pickle").resolve()),
                    str((p / f"{loc}_evaluation_query.pickle").resolve()),
                ),
                "val": EvalSetFiles(
                    str((p / f"{loc}_val_evaluation_database.pickle").resolve()),
                    str((p / f"{loc}_val_evaluation_query.pickle").resolve()),
                ),
            },
        )

    def _spec(self) -> dict:
        """The configuration that determines the prepared files (no paths: the dataset may move)."""
        d = asdict(self)
        for k in ("root", "image_root", "prepared_dir", "index_path", "generated"):
            d.pop(k)
        d["images"] = bool(self.image_root)
        return json.loads(json.dumps(d))

    def _runs(self) -> tuple[list[str], list[str], list[str]]:
        all_runs = list_runs(Path(self.root) / self.location)
        if not all_runs:
            raise DataFormatError(f"{Path(self.root) / self.location}: no run folders")
        train_runs = select_runs(all_runs, self.train_runs, self.drop_last_train_run, "data.benchmark.train_runs")
        eval_runs = select_runs(all_runs, self.eval_runs, False, "data.benchmark.eval_runs")
        return all_runs, train_runs, eval_runs

    def _sources(self, manifest: dict | None) -> dict:
        """Fingerprints of everything ``prepare`` reads, keyed by paths relative to ``root`` / ``image_root``."""
        all_runs, train_runs, eval_runs = self._runs()
        root = Path(self.root)
        csvs = {}
        for runs, csv in ((train_runs, self.train_csv), (eval_runs, self.eval_csv)):
            for run in runs:
                rel = f"{self.location}/{run}/{csv}"
                if not (root / rel).is_file():
                    raise DataFormatError(f"{root / rel}: location CSV missing")
                csvs[rel] = file_fingerprint(root / rel)
        out: dict = {"runs": all_runs, "csv": csvs}
        idx, is_source = self._index_file(manifest)
        if idx is not None and is_source:
            rel = os.path.relpath(idx.absolute(), Path(self.image_root).absolute())
            out["lidar2image"] = {"path": rel.replace(os.sep, "/"), **file_fingerprint(idx)}
        elif idx is not None:
            out["images"] = {
                run: _listing_hash(Path(self.image_root) / run, ".png")
                for run in sorted(set(train_runs) | set(eval_runs))
            }
        return out

    def is_prepared(self) -> bool:
        """The manifest is complete, for this configuration and these source files, and every file it
        lists is there (as it is: a prepared file edited by hand is validated, not silently rebuilt)."""
        m = self._read_manifest()
        if m is None or m.get("format") != MANIFEST_FORMAT or not m.get("complete") or m.get("spec") != self._spec():
            return False
        try:
            if m.get("sources") != json.loads(json.dumps(self._sources(m))):
                return False
        except (DataFormatError, OSError, ValueError):
            return False
        return all((self._prepared / name).is_file() for name in (m.get("outputs") or {}))

    # ------------------------------------------------------------------ building
    def _read_run(self, run: str, folder: str, csv: str) -> tuple[list[str], Locations]:
        loc = read_locations_csv(Path(self.root) / self.location / run / csv)
        rel = [f"{self.location}/{run}/{folder}/{int(t)}.bin" for t in loc.timestamps]
        return rel, loc

    def build(self) -> PreparedBuild:
        """Compute and check everything ``prepare`` writes, in memory; writes nothing.

        Raises:
            ValueError / DataFormatError naming the config key or file: an empty training or validation
            area, an evaluation set without a query that has a true neighbour, images missing for a
            run, an existing index lacking timestamps that the prepared sets use.
        """
        t0 = time.perf_counter()
        manifest = self._read_manifest()
        sources = self._sources(manifest)
        all_runs, train_runs, eval_runs = self._runs()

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
            first = np.asarray([r == train_runs[0] for r in run_all], dtype=bool) & ~in_test
            val_regions = [auto_val_region(pos_all[first], self.test_regions, self.val_half_size)]
            log.info("automatic validation region: %s", val_regions[0])
        in_val = in_regions(pos_all, val_regions) & ~in_test
        train_mask = ~in_test & ~in_val
        summary: dict = {
            "runs": len(all_runs),
            "train_runs": len(train_runs),
            "eval_runs": len(eval_runs),
            "val_regions": val_regions,
        }
        out = self.files()
        outputs: dict[Path, bytes] = {}
        tuples_by_name: dict[str, dict[int, TrainingTuple]] = {}
        for name, mask, path in (("train", train_mask, out.train_tuples), ("val", in_val, out.val_tuples)):
            idx = np.flatnonzero(mask)
            if idx.size == 0:
                raise ValueError(f"data.benchmark: the {name} area holds no submaps; check test_regions / val_regions")
            tuples = build_training_tuples(
                [rel_all[i] for i in idx], ts_all[idx], pos_all[idx], self.positive_radius, self.negative_radius
            )
            tuples_by_name[name] = tuples
            outputs[Path(path)] = pickle.dumps(tuples, protocol=4)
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
        eval_sets: dict[str, tuple[list[dict], list[dict]]] = {}
        for name, db, q in (("test", test_db, test_q), ("val", val_db, val_q)):
            db_sets, q_sets = build_evaluation_sets(db, q, self.eval_radius)
            n_eval = sum(
                1 for n, s in enumerate(q_sets) for e in s.values() if any(e[m] for m in range(len(q_sets)) if m != n)
            )
            summary[f"{name}_database"] = sum(len(s) for s in db_sets)
            summary[f"{name}_queries"] = sum(len(s) for s in q_sets)
            summary[f"{name}_queries_with_positives"] = n_eval
            if n_eval == 0:
                raise ValueError(
                    f"data.benchmark: the {name} evaluation set has no query with a true neighbour within "
                    f"{self.eval_radius} m"
                )
            eval_sets[name] = (db_sets, q_sets)
            files = out.eval_sets[name]
            outputs[Path(files.database)] = pickle.dumps(db_sets, protocol=4)
            outputs[Path(files.query)] = pickle.dumps(q_sets, protocol=4)

        index, index_is_source = None, False
        if self.image_root:
            lidar_ts = {r: np.unique(np.concatenate(v)) for r, v in lidar_ts_by_run.items()}
            path, index_is_source = self._index_file(manifest)
            if index_is_source:
                index = read_lidar2image_index(path)
                summary["lidar2image"] = self._check_existing_index(path, index, lidar_ts)
            else:
                index, summary["lidar2image"] = self._build_lidar2image(lidar_ts)
                outputs[path] = pickle.dumps(index, protocol=4)
        summary["seconds"] = round(time.perf_counter() - t0, 2)
        return PreparedBuild(
            outputs, tuples_by_name, eval_sets, index, index_is_source, sources, json.loads(json.dumps(summary))
        )

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        """Build tuples, evaluation sets and (with images, if there is none) the lidar->image index.

        Nothing is written until every check passed (:meth:`build`); then each file atomically and the
        manifest last. Raises :class:`SourceFileError` (before writing anything) if a file to write
        exists and an earlier ``prepare`` did not write it."""
        if self.is_prepared() and not force:
            return self._read_manifest()["summary"]
        build = self.build()
        self._write(build)
        return build.summary

    def _write(self, build: PreparedBuild) -> None:
        prepared = self._prepared
        old = self._read_manifest()
        for path in build.outputs:
            # re-read once before refusing: a concurrent prepare (parallel sweep jobs) may have claimed it since
            if path.exists() and not self._owned(path, old) and not self._owned(path, self._read_manifest()):
                raise SourceFileError(
                    f"{path}: exists and was not written by minklocpp prepare (a source file?); nothing was written. "
                    f"Set data.prepared_dir to a folder of its own (now {prepared})"
                )
        names = {
            os.path.relpath(p.absolute(), prepared.absolute()).replace(os.sep, "/"): bytes_fingerprint(b)
            for p, b in build.outputs.items()
        }
        head = {"format": MANIFEST_FORMAT, "spec": self._spec(), "sources": build.sources}
        previous = (old or {}).get("outputs") if (old or {}).get("format") == MANIFEST_FORMAT else None
        try:
            atomic_write_json(
                prepared / MANIFEST, {**head, "complete": False, "outputs": previous or {}, "pending": names}
            )
        except PermissionError as e:
            raise PermissionError(
                f"{prepared}: cannot write the prepared files here ({e.strerror}); set data.prepared_dir to a "
                "writable folder"
            ) from None
        for path, data in build.outputs.items():
            atomic_write_bytes(path, data)
        where = {
            "root": str(Path(self.root).absolute()),
            "image_root": str(Path(self.image_root).absolute()) if self.image_root else None,
        }
        atomic_write_json(
            prepared / MANIFEST,
            {**head, "complete": True, "outputs": names, "summary": build.summary, "prepared_from": where},
        )

    def _check_existing_index(
        self, path: Path, index: dict[int, list[int]], lidar_ts_by_run: dict[str, np.ndarray]
    ) -> dict:
        """An existing index is used as it is: it must list images for every submap the sets use."""
        need = np.unique(np.concatenate(list(lidar_ts_by_run.values()))) if lidar_ts_by_run else np.zeros(0, np.int64)
        missing = [int(t) for t in need if not index.get(int(t))]
        if missing:
            raise DataFormatError(
                f"{path}: no images for {len(missing)} of the {need.size} lidar timestamps the prepared sets use "
                f"(e.g. {missing[0]}); "
                "this index is used as it is and never rewritten: set data.benchmark.index_path to a new file in "
                "data.prepared_dir to build one"
            )
        return {"path": str(path), "source": "existing", "lidar_timestamps": len(index)}

    def _build_lidar2image(self, lidar_ts_by_run: dict[str, np.ndarray]) -> tuple[dict[int, list[int]], dict]:
        """The k closest images in time, within the same run (RobotCar runs never overlap in time)."""
        index: dict[int, list[int]] = {}
        missing_runs = []
        for run, lts in lidar_ts_by_run.items():
            folder = Path(self.image_root) / run
            stems = sorted(int(p.stem) for p in folder.glob("*.png") if p.stem.isdigit()) if folder.is_dir() else []
            img_ts = np.asarray(stems, dtype=np.int64)
            if img_ts.size == 0:
                missing_runs.append(run)
                continue
            near = nearest_in_time(lts, img_ts, self.num_images)
            for t, row in zip(lts, near):
                index[int(t)] = [int(x) for x in row]
        if missing_runs:
            raise DataFormatError(
                f"{self.image_root}: no <image_ts>.png images for runs "
                f"{missing_runs[:3]}{'...' if len(missing_runs) > 3 else ''}"
            )
        max_dt = max((abs(v[0] - k) for k, v in index.items()), default=0)
        path, _ = self._index_file()
        return index, {
            "path": str(path),
            "source": "built",
            "lidar_timestamps": len(index),
            "max_closest_dt_ms": max_dt / 1000.0,
        }


def _listing_hash(folder: Path, suffix: str) -> str | None:
    """sha256 of the sorted names of the ``*<suffix>`` files in ``folder`` (None: no folder)."""
    if not folder.is_dir():
        return None
    names = sorted(e.name for e in os.scandir(folder) if e.name.endswith(suffix) and not e.name.startswith("."))
    return hashlib.sha256("\n".join(names).encode()).hexdigest()
