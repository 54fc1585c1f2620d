"""The authors' Oxford layout, planted by hand for the data-side tests: the tiny
PointNetVLAD dataset (tests/tinydata.py) plus the pickles the authors publish in ``benchmark_datasets/``
and ``images/lidar2image_ndx.pickle``, and byte-level snapshots to prove sources are never touched."""

from __future__ import annotations

import hashlib
import pickle
from pathlib import Path

import numpy as np

from minklocpp.data.benchmark.pnv import nearest_in_time
from minklocpp.data.formats import read_locations_csv
from minklocpp.data.tuples import build_evaluation_sets, build_training_tuples
from tinydata import TEST_REGIONS, VAL_REGIONS, write_tiny_pnv
from tinyrun import tiny_overrides

AUTHORS_PICKLES = (
    "training_queries_baseline.pickle",
    "test_queries_baseline.pickle",
    "oxford_evaluation_database.pickle",
    "oxford_evaluation_query.pickle",
)


def _rows(root: Path, run: str, folder: str, csv: str) -> tuple[list[str], np.ndarray, np.ndarray]:
    loc = read_locations_csv(root / "oxford" / run / csv)
    return [f"oxford/{run}/{folder}/{int(t)}.bin" for t in loc.timestamps], loc.timestamps, loc.positions


def plant_authors_layout(base: Path, with_index: bool = True, num_points: int = 64) -> dict:
    """A tiny ``benchmark_datasets`` with the authors' files as they publish them (protocol 2, their
    own key order), and ``images/lidar2image_ndx.pickle`` if ``with_index``. Returns tinydata's info."""
    info = write_tiny_pnv(base / "benchmark_datasets", num_points=num_points)
    root, runs = info["root"], info["runs"]
    rel, ts, pos = [], [], []
    for run in runs:
        r, t, p = _rows(root, run, "pointcloud_20m_10overlap", "pointcloud_locations_20m_10overlap.csv")
        rel, ts, pos = rel + r, ts + list(t), pos + list(p)

    def pnv(tuples: dict) -> dict:  # the PointNetVLAD dict format
        return {
            i: {
                "query": t.rel_scan_filepath,
                "positives": t.positives.tolist(),
                "negatives": [j for j in range(len(tuples)) if j not in set(t.non_negatives.tolist())],
            }
            for i, t in tuples.items()
        }

    train = pnv(build_training_tuples(rel, np.asarray(ts), np.asarray(pos)))
    test = pnv(build_training_tuples(rel[:8], np.asarray(ts[:8]), np.asarray(pos[:8])))
    evals = [_rows(root, run, "pointcloud_20m", "pointcloud_locations_20m.csv") for run in runs]
    db, q = build_evaluation_sets([(r, p) for r, _, p in evals], [(r, p) for r, _, p in evals])
    (root / "training_queries_baseline.pickle").write_bytes(pickle.dumps(train, protocol=2))
    (root / "test_queries_baseline.pickle").write_bytes(pickle.dumps(test, protocol=2))
    (root / "oxford_evaluation_database.pickle").write_bytes(pickle.dumps(db, protocol=2))
    (root / "oxford_evaluation_query.pickle").write_bytes(pickle.dumps(q, protocol=2))
    if with_index:
        index = {}
        for run in runs:
            img_ts = sorted(int(p.stem) for p in (info["image_root"] / run).glob("*.png"))
            lidar = np.concatenate(
                [
                    _rows(root, run, f, c)[1]
                    for f, c in (
                        ("pointcloud_20m_10overlap", "pointcloud_locations_20m_10overlap.csv"),
                        ("pointcloud_20m", "pointcloud_locations_20m.csv"),
                    )
                ]
            )
            for t, row in zip(lidar, nearest_in_time(lidar, np.asarray(img_ts), 20)):
                index[int(t)] = [int(x) for x in row]
        (info["image_root"] / "lidar2image_ndx.pickle").write_bytes(pickle.dumps(index, protocol=2))
    return info


def snapshot(*folders: Path) -> dict[str, str]:
    """sha256 of every file under ``folders`` (relative path -> hash): equal snapshots, equal bytes."""
    out = {}
    for folder in folders:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                out[str(p)] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def data_overrides(info: dict, tmp: Path, prepared: Path | None = None, index: bool = False) -> list[str]:
    """``data=oxford`` on the planted layout with the tiny squares; ``prepared`` None keeps the config's
    default prepared folder (``<paths.data_dir>/prepared/oxford``), ``index`` False the default index."""
    drop = ("data.prepared_dir", "data.benchmark.index_path")
    out = [o for o in tiny_overrides(info, tmp, data_only=True) if not o.startswith(drop)]
    if prepared is not None:
        out.append(f"data.prepared_dir={prepared}")
    if index:
        out.append(f"data.benchmark.index_path={prepared}/lidar2image_ndx.pickle")
    return out


def oxford_pickles_overrides(info: dict, tmp: Path, **files: str) -> list[str]:
    """``data=oxford_pickles`` on the planted authors' folder (``files``: replace a pickle path)."""
    root = info["root"]
    out = [
        "data=oxford_pickles",
        f"data.root={root}",
        f"data.image_root={info['image_root']}",
        f"data.loader.num_points={info['num_points']}",
        f"paths.log_dir={tmp / 'logs'}",
        f"paths.data_dir={tmp / 'data'}",
    ]
    out += [f"data.benchmark.{k}={v}" for k, v in files.items()]
    return out


__all__ = [
    "AUTHORS_PICKLES",
    "TEST_REGIONS",
    "VAL_REGIONS",
    "data_overrides",
    "oxford_pickles_overrides",
    "plant_authors_layout",
    "snapshot",
]
