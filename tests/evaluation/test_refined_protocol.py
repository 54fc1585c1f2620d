"""The refined protocol: training on Oxford + in-house tuples and evaluation on every set, read from
pickles in the public PointNetVLAD formats (dict tuples, evaluation pickles, in-house centroid CSVs),
written here by hand on a tiny dataset."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest

from minklocpp.data.formats import Locations, write_cloud_bin, write_locations_csv
from minklocpp.data.tuples import build_evaluation_sets, build_training_tuples
from tinydata import write_tiny_pnv
from tinyrun import run_hydra_main, run_script

pytestmark = pytest.mark.slow

INHOUSE = ("business", "residential", "university")


def _inhouse_run(root, name, places, rng, base):
    ts = 1_500_000_000_000_000 + np.arange(places) * 1_000_000 + hash(name) % 1000 * 10_000_000
    north = base[0] + np.arange(places) * 10.0 + rng.normal(0, 0.5, places)
    east = np.full(places, base[1]) + rng.normal(0, 0.5, places)
    write_locations_csv(
        root / "inhouse_datasets" / name / "pointcloud_centroids_25.csv", Locations(ts.astype(np.int64), north, east)
    )
    rels = []
    for i, t in enumerate(ts):
        rel = f"inhouse_datasets/{name}/pointcloud_25m_25/{int(t)}.bin"
        write_cloud_bin(root / rel, np.clip(base[2][i] + rng.normal(0, 0.01, base[2][i].shape), -1, 1))
        rels.append(rel)
    return rels, ts, np.c_[north, east]


def write_refined(root):
    """Tiny Oxford (PointNetVLAD layout) + three in-house sets of two runs, and the refined pickles."""
    info = write_tiny_pnv(root, runs=2, places=16, num_points=64)
    rng = np.random.default_rng(3)
    train = ([], [], [])
    ox = [[], []]
    from minklocpp.data.formats import read_locations_csv

    for run in info["runs"]:
        for folder, csv, target in (
            ("pointcloud_20m_10overlap", "pointcloud_locations_20m_10overlap.csv", train),
            ("pointcloud_20m", "pointcloud_locations_20m.csv", None),
        ):
            loc = read_locations_csv(root / "oxford" / run / csv)
            rels = [f"oxford/{run}/{folder}/{int(t)}.bin" for t in loc.timestamps]
            if target is not None:
                target[0].extend(rels), target[1].extend(loc.timestamps), target[2].extend(loc.positions)
            else:
                ox[0].append(rels), ox[1].append(loc.positions)
    sets = {"oxford": (list(zip(ox[0], ox[1])),)}
    for k, s in enumerate(INHOUSE):
        base = (1000.0 * (k + 1), 500.0, rng.uniform(-1, 1, (8, 64, 3)))
        runs = [_inhouse_run(root, f"{s}_run{r}", 8, rng, base) for r in (1, 2)]
        rels, ts, pos = runs[0]
        train[0].extend(rels), train[1].extend(ts), train[2].extend(pos)  # run 1 trains, as in the refined split
        sets[s] = ([(r[0], r[2]) for r in runs],)
    tuples = build_training_tuples(train[0], np.asarray(train[1]), np.asarray(train[2]), 10.0, 50.0)
    n = len(tuples)
    pnv = {
        i: {
            "query": t.rel_scan_filepath,
            "positives": t.positives.tolist(),
            "negatives": np.setdiff1d(np.arange(n), t.non_negatives).tolist(),
        }
        for i, t in tuples.items()
    }
    (root / "training_queries_refine.pickle").write_bytes(pickle.dumps(pnv, protocol=2))
    for name, (runs,) in sets.items():
        db, q = build_evaluation_sets(runs, runs, 25.0)
        (root / f"{name}_evaluation_database.pickle").write_bytes(pickle.dumps(db, protocol=2))
        (root / f"{name}_evaluation_query.pickle").write_bytes(pickle.dumps(q, protocol=2))
    return info


def test_refined_protocol_trains_and_scores_every_set(tmp_path):
    root = tmp_path / "benchmark_datasets"
    write_refined(root)
    common = [
        "data=refined_pickles",
        f"data.root={root}",
        "modality=cloud",
        "data.loader.num_points=64",
        "data.loader.quantization_step=0.05",
        "data.loader.eval_batch_size=16",
        "trainer.enable_progress_bar=false",
        "trainer.enable_model_summary=false",
        f"paths.log_dir={tmp_path / 'logs'}",
        f"paths.data_dir={tmp_path / 'data'}",
        "threads=1",
    ]
    run = tmp_path / "run"
    proc = run_script(
        "train.py",
        common
        + [
            "callbacks.checkpoint.monitor=null",
            "trainer.max_epochs=1",
            "+trainer.limit_train_batches=1",
            f"hydra.run.dir={run}",
        ],
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    out = tmp_path / "eval"
    proc = run_script(
        "eval.py",
        common
        + [
            f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}",
            "eval.sets=[oxford,business,residential,university]",
            f"hydra.run.dir={out}",
        ],
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    res = json.loads((out / "results.json").read_text())
    assert set(res["sets"]) == {"oxford", "business", "residential", "university"}
    for name, r in res["sets"].items():
        # two runs per set: both ordered pairs are evaluated, every query has a true neighbour
        assert r["cloud"]["num_pairs"] == 2 and 0 <= r["cloud"]["ar1"] <= 100
    # eval_set=test is the Oxford set: the same numbers at the top level
    assert res["cloud"]["ar1"] == pytest.approx(res["sets"]["oxford"]["cloud"]["ar1"])
    assert "Evaluation sets (eval.sets)" in proc.stdout
    bad = run_hydra_main(
        "eval.py",
        common
        + [f"ckpt_path={run / 'checkpoints' / 'last.ckpt'}", "eval.sets=[campus]", f"hydra.run.dir={tmp_path / 'bad'}"],
    )
    assert bad.returncode != 0 and "eval.sets: ['campus'] are not evaluation sets" in bad.stderr
