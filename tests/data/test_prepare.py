"""prepare: tuples, evaluation sets and the lidar->image index against brute-force computations; the
sources are read-only: prepare writes into a prepared folder of its own, atomically, only after every check
passed, builds lidar2image_ndx.pickle only if missing, and recognises a moved dataset."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest

from data_layout import data_overrides, oxford_pickles_overrides, plant_authors_layout, snapshot
from minklocpp.data.benchmark import PNVBenchmark, SourceFileError
from minklocpp.data.benchmark.base import MANIFEST
from minklocpp.data.benchmark.pnv import auto_val_region, in_regions, nearest_in_time
from minklocpp.data.formats import (
    read_cloud_bin,
    read_image,
    read_lidar2image_index,
    read_locations_csv,
    write_cloud_bin,
)
from minklocpp.data.tuples import TrainingTuple, load_evaluation_sets, load_training_tuples
from tinydata import TEST_REGIONS, VAL_REGIONS
from tinyrun import run_hydra_main, run_script


def _all_train_rows(bench):
    rows = []
    runs = sorted(p.name for p in (Path(bench.root) / "oxford").iterdir())
    for run in runs:
        loc = read_locations_csv(Path(bench.root) / "oxford" / run / bench.train_csv)
        for t, n, e in zip(loc.timestamps, loc.northing, loc.easting):
            rows.append((f"oxford/{run}/{bench.train_folder}/{int(t)}.bin", int(t), n, e))
    return rows


def _inside(n, e, regions):
    return any(abs(n - rn) < h and abs(e - re) < h for rn, re, h in regions)


def test_training_tuples_match_brute_force(tiny_benchmark):
    summary = tiny_benchmark.prepare(progress=False)
    files = tiny_benchmark.files()
    rows = _all_train_rows(tiny_benchmark)
    test, val = tiny_benchmark.test_regions, tiny_benchmark.val_regions
    expect = {
        "train": [r for r in rows if not _inside(r[2], r[3], test) and not _inside(r[2], r[3], val)],
        "val": [r for r in rows if _inside(r[2], r[3], val) and not _inside(r[2], r[3], test)],
    }
    for name, path in (("train", files.train_tuples), ("val", files.val_tuples)):
        tuples = load_training_tuples(path)
        exp = expect[name]
        assert len(tuples) == len(exp) == summary[f"{name}_tuples"]
        assert [t.rel_scan_filepath for t in tuples.values()] == [r[0] for r in exp]
        for i, t in tuples.items():
            pi = np.array(exp[i][2:])
            d = [float(np.hypot(*(np.array(r[2:]) - pi))) for r in exp]
            assert t.positives.tolist() == [j for j in range(len(exp)) if d[j] <= 10.0 and j != i]
            assert t.non_negatives.tolist() == [j for j in range(len(exp)) if d[j] <= 50.0]
            assert t.timestamp == exp[i][1]
            np.testing.assert_allclose(t.position, pi)


def test_evaluation_sets_match_brute_force(tiny_benchmark):
    tiny_benchmark.prepare(progress=False)
    files = tiny_benchmark.files()
    root = Path(tiny_benchmark.root)
    runs = sorted(p.name for p in (root / "oxford").iterdir())
    test, val = tiny_benchmark.test_regions, tiny_benchmark.val_regions
    per_run = []
    for run in runs:
        loc = read_locations_csv(root / "oxford" / run / tiny_benchmark.eval_csv)
        per_run.append(
            [
                (f"oxford/{run}/pointcloud_20m/{int(t)}.bin", n, e)
                for t, n, e in zip(loc.timestamps, loc.northing, loc.easting)
            ]
        )
    for name, db_rule, q_rule in (
        ("test", lambda n, e: True, lambda n, e: _inside(n, e, test)),
        ("val", lambda n, e: not _inside(n, e, test), lambda n, e: _inside(n, e, val) and not _inside(n, e, test)),
    ):
        db, q = load_evaluation_sets(files.eval_sets[name].database, files.eval_sets[name].query)
        assert len(db) == len(q) == len(runs)
        for r in range(len(runs)):
            exp_db = [x for x in per_run[r] if db_rule(x[1], x[2])]
            exp_q = [x for x in per_run[r] if q_rule(x[1], x[2])]
            assert [e["query"] for e in db[r].values()] == [x[0] for x in exp_db]
            assert [e["query"] for e in q[r].values()] == [x[0] for x in exp_q]
            assert len(exp_q) > 0
            for i, x in enumerate(exp_q):
                for m in range(len(runs)):
                    if m == r:
                        assert m not in q[r][i]
                        continue
                    dbm = [y for y in per_run[m] if db_rule(y[1], y[2])]
                    truth = [j for j, y in enumerate(dbm) if np.hypot(y[1] - x[1], y[2] - x[2]) <= 25.0]
                    assert q[r][i][m] == truth


def test_lidar2image_index_is_the_closest_images_in_time(tiny_benchmark, tiny_pnv):
    tiny_benchmark.prepare(progress=False)
    index = read_lidar2image_index(tiny_benchmark.files().lidar2image)
    run = tiny_pnv["runs"][1]
    img_ts = sorted(int(p.stem) for p in (tiny_pnv["image_root"] / run).glob("*.png"))
    loc = read_locations_csv(Path(tiny_benchmark.root) / "oxford" / run / tiny_benchmark.train_csv)
    for t in loc.timestamps[:5]:
        expect = sorted(img_ts, key=lambda x: (abs(x - int(t)), x))[:20]
        assert index[int(t)] == expect


def test_nearest_in_time_edges():
    img = np.array([10, 20, 30])
    assert nearest_in_time(np.array([0]), img, 5).tolist() == [[10, 20, 30]]
    assert nearest_in_time(np.array([25]), img, 2).tolist() == [[20, 30]]


def test_prepare_is_idempotent_and_force_rebuilds(tiny_benchmark):
    s1 = tiny_benchmark.prepare(progress=False)
    assert tiny_benchmark.is_prepared()
    train = Path(tiny_benchmark.files().train_tuples)
    mtime = train.stat().st_mtime_ns
    assert tiny_benchmark.prepare(progress=False) == s1
    assert train.stat().st_mtime_ns == mtime
    tiny_benchmark.prepare(force=True, progress=False)
    assert train.stat().st_mtime_ns != mtime


def test_spec_change_invalidates_preparation(tiny_benchmark):
    tiny_benchmark.prepare(progress=False)
    tiny_benchmark.positive_radius = 12.5
    assert not tiny_benchmark.is_prepared()


@pytest.mark.parametrize("key,value", [("positive_radius", 0.0), ("eval_radius", -1.0), ("negative_radius", 5.0)])
def test_bad_thresholds_name_the_key(tiny_pnv, key, value):
    from minklocpp.data.benchmark import PNVBenchmark

    with pytest.raises(ValueError, match=key):
        PNVBenchmark(root=str(tiny_pnv["root"]), **{key: value})


def test_in_regions_is_strict_and_auto_val_region_avoids_test():
    pos = np.array([[0.0, 0.0], [150.0, 0.0], [149.9, 0.0]])
    assert in_regions(pos, [[0.0, 0.0, 150.0]]).tolist() == [True, False, True]
    route = np.c_[np.arange(0, 2000, 10.0), np.zeros(200)]
    box = auto_val_region(route, [[500.0, 0.0, 150.0]], 100.0)
    assert abs(box[0] - 500.0) >= 250.0
    assert in_regions(route, [box]).sum() == 19  # a full +-100 m window of a 10 m spaced route


# ----------------------------------------------------------------------------- the authors' pickles


def test_minkloc_trainingtuple_pickles_load_through_the_shim(tmp_path):
    """A pickle whose class path is ``datasets.oxford.TrainingTuple`` (the authors' code)."""
    import sys
    import types

    mod = types.ModuleType("datasets.oxford")

    class TrainingTupleOrig:  # the authors' class: a plain object with these attributes
        def __init__(self, id, timestamp, rel_scan_filepath, positives, non_negatives, position):  # noqa: A002
            self.id, self.timestamp, self.rel_scan_filepath = id, timestamp, rel_scan_filepath
            self.positives, self.non_negatives, self.position = positives, non_negatives, position

    TrainingTupleOrig.__module__, TrainingTupleOrig.__qualname__, TrainingTupleOrig.__name__ = (
        "datasets.oxford",
        "TrainingTuple",
        "TrainingTuple",
    )
    mod.TrainingTuple = TrainingTupleOrig
    pkg = types.ModuleType("datasets")
    pkg.oxford = mod
    sys.modules["datasets"], sys.modules["datasets.oxford"] = pkg, mod
    try:
        data = {
            i: TrainingTupleOrig(
                i,
                100 + i,
                f"oxford/r/pointcloud_20m_10overlap/{100 + i}.bin",
                np.array([1 - i]),
                np.array([0, 1]),
                np.array([1.0, 2.0 + i]),
            )
            for i in range(2)
        }
        path = tmp_path / "training_queries_baseline.pickle"
        path.write_bytes(pickle.dumps(data))
    finally:
        del sys.modules["datasets"], sys.modules["datasets.oxford"]
    tuples = load_training_tuples(path)
    assert isinstance(tuples[0], TrainingTuple)
    assert tuples[1].positives.tolist() == [0] and tuples[1].timestamp == 101
    np.testing.assert_allclose(tuples[1].position, [1.0, 3.0])


def test_pointnetvlad_dict_pickles_load_with_positions_from_csv(tiny_pnv, tmp_path):
    run = tiny_pnv["runs"][0]
    loc = read_locations_csv(tiny_pnv["root"] / "oxford" / run / "pointcloud_locations_20m_10overlap.csv")
    rel = [f"oxford/{run}/pointcloud_20m_10overlap/{int(t)}.bin" for t in loc.timestamps[:4]]
    obj = {
        i: {
            "query": rel[i],
            "positives": [j for j in range(4) if abs(i - j) == 1],
            "negatives": [j for j in range(4) if abs(i - j) >= 3],
        }
        for i in range(4)
    }
    path = tmp_path / "pnv.pickle"
    path.write_bytes(pickle.dumps(obj))
    tuples = load_training_tuples(path, tiny_pnv["root"])
    assert tuples[0].positives.tolist() == [1]
    assert tuples[0].non_negatives.tolist() == [0, 1, 2]
    np.testing.assert_allclose(tuples[2].position, [loc.northing[2], loc.easting[2]])


@pytest.mark.parametrize(
    "broken,match",
    [
        ({0: {"query": "a", "positives": []}}, "negatives"),
        ({0: object()}, "unknown tuple element|refusing"),
    ],
)
def test_bad_tuple_pickles_name_the_problem(tmp_path, broken, match):
    path = tmp_path / "bad.pickle"
    try:
        path.write_bytes(pickle.dumps(broken))
    except (pickle.PicklingError, AttributeError, TypeError):
        pytest.skip("object not picklable here")
    from minklocpp.data.formats import DataFormatError

    with pytest.raises(DataFormatError, match=match):
        load_training_tuples(path, tmp_path)


# ----------------------------------------------------------------------------- formats round trip


def test_cloud_and_image_readers_round_trip_byte_exactly(tmp_path, tiny_pnv):
    pts = np.random.default_rng(1).uniform(-1, 1, (4096, 3))
    p = tmp_path / "x.bin"
    write_cloud_bin(p, pts)
    assert p.stat().st_size == 4096 * 24
    back = read_cloud_bin(p)
    assert back.tobytes() == pts.astype("<f8").tobytes()
    write_cloud_bin(tmp_path / "y.bin", back)
    assert (tmp_path / "y.bin").read_bytes() == p.read_bytes()
    img = next((tiny_pnv["image_root"] / tiny_pnv["runs"][0]).glob("*.png"))
    arr = read_image(img)
    assert arr.dtype == np.uint8 and arr.shape == (24, 32, 3)
    from minklocpp.data.formats import write_image

    write_image(tmp_path / "i.png", arr)
    assert np.array_equal(read_image(tmp_path / "i.png"), arr)


def test_locations_csv_round_trip(tmp_path):
    from minklocpp.data.formats import Locations, write_locations_csv

    loc = Locations(
        np.array([1400000000000001, 1400000000000002]),
        np.array([5735000.123456789, 1.5]),
        np.array([620000.987654321, -2.25]),
    )
    write_locations_csv(tmp_path / "l.csv", loc)
    back = read_locations_csv(tmp_path / "l.csv")
    assert back.timestamps.tolist() == loc.timestamps.tolist()
    assert back.northing.tobytes() == loc.northing.tobytes() and back.easting.tobytes() == loc.easting.tobytes()
    write_locations_csv(tmp_path / "m.csv", back)
    assert (tmp_path / "m.csv").read_bytes() == (tmp_path / "l.csv").read_bytes()


def test_wrong_size_bin_names_the_file(tmp_path):
    from minklocpp.data.formats import DataFormatError

    p = tmp_path / "bad.bin"
    write_cloud_bin(p, np.zeros((10, 3)))
    with pytest.raises(DataFormatError, match=r"bad\.bin.*10 points.*4096"):
        read_cloud_bin(p)


# --------------------------------------------------------------------------- the sources are read-only


def _bench(info: dict, prepared: Path, **kw) -> PNVBenchmark:
    return PNVBenchmark(
        root=str(info["root"]),
        image_root=str(info["image_root"]),
        prepared_dir=str(prepared),
        test_regions=TEST_REGIONS,
        val_regions=VAL_REGIONS,
        **kw,
    )


def test_prepare_writes_its_own_folder_and_leaves_every_source_byte(tmp_path):
    """Before: prepare wrote over the authors' training/evaluation pickles and rebuilt their index.
    After: exit 0, every source byte unchanged, outputs in <paths.data_dir>/prepared/oxford."""
    info = plant_authors_layout(tmp_path)
    before = snapshot(info["root"], info["image_root"])
    proc = run_script("prepare.py", data_overrides(info, tmp_path))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert snapshot(info["root"], info["image_root"]) == before
    prepared = tmp_path / "data" / "prepared" / "oxford"
    manifest = json.loads((prepared / MANIFEST).read_text())
    assert manifest["complete"] is True
    assert sorted(manifest["outputs"]) == sorted(
        [
            "training_queries_baseline.pickle",
            "val_queries_baseline.pickle",
            "oxford_evaluation_database.pickle",
            "oxford_evaluation_query.pickle",
            "oxford_val_evaluation_database.pickle",
            "oxford_val_evaluation_query.pickle",
        ]
    )
    # the authors' index is used as it is, not rebuilt beside it
    assert manifest["sources"]["lidar2image"]["path"] == "lidar2image_ndx.pickle"
    assert not (prepared / "lidar2image_ndx.pickle").exists()
    # paths in the manifest are relative to the dataset
    assert all(not Path(k).is_absolute() for k in manifest["sources"]["csv"])
    # data=oxford_pickles on the same, untouched folder still validates clean
    proc = run_script("validate.py", oxford_pickles_overrides(info, tmp_path))
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert " 0 errors" in proc.stdout.splitlines()[-1]
    # and its data module loads them (pre-flight included) without writing anything
    from hydra import compose, initialize_config_dir

    from minklocpp.tasks.common import build_datamodule
    from tinydata import CONF

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(
            "train", overrides=oxford_pickles_overrides(info, tmp_path) + ["callbacks.checkpoint.monitor=null"]
        )
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup()
    assert len(dm.train_tuples) == len(pickle.loads((info["root"] / "training_queries_baseline.pickle").read_bytes()))
    assert snapshot(info["root"], info["image_root"]) == before


def test_failing_prepare_leaves_nothing_behind(tmp_path):
    """Before: "no query with a true neighbour" left an empty query pickle (over the authors' one).
    After: exit 1 naming the check, no prepared folder at all, sources unchanged."""
    info = plant_authors_layout(tmp_path)
    before = snapshot(info["root"], info["image_root"])
    prepared = tmp_path / "prepared"
    proc = run_hydra_main("prepare.py", data_overrides(info, tmp_path, prepared) + ["data.benchmark.eval_radius=0.001"])
    assert proc.returncode == 1
    assert "no query with a true neighbour" in proc.stderr
    assert not prepared.exists()
    assert snapshot(info["root"], info["image_root"]) == before


def test_prepare_refuses_to_overwrite_a_file_it_did_not_write(tmp_path):
    """prepared_dir pointed at the authors' folder (the old default): SourceFileError naming the
    authors' pickle, raised before anything is written."""
    info = plant_authors_layout(tmp_path)
    before = snapshot(info["root"], info["image_root"])
    bench = _bench(info, info["root"])
    with pytest.raises(SourceFileError, match=r"training_queries_baseline\.pickle.*not written by minklocpp"):
        bench.prepare(progress=False)
    assert snapshot(info["root"], info["image_root"]) == before
    assert not (info["root"] / MANIFEST).exists()
    proc = run_hydra_main("prepare.py", data_overrides(info, tmp_path, info["root"]))
    assert proc.returncode == 1 and "training_queries_baseline.pickle" in proc.stderr
    assert snapshot(info["root"], info["image_root"]) == before


def test_lidar2image_index_is_built_only_if_missing_and_into_the_prepared_folder(tmp_path):
    info = plant_authors_layout(tmp_path, with_index=False)
    before = snapshot(info["root"], info["image_root"])
    bench = _bench(info, tmp_path / "prepared")
    summary = bench.prepare(progress=False)
    assert summary["lidar2image"]["source"] == "built"
    assert bench.files().lidar2image == str((tmp_path / "prepared" / "lidar2image_ndx.pickle").resolve())
    assert not (info["image_root"] / "lidar2image_ndx.pickle").exists()
    assert snapshot(info["root"], info["image_root"]) == before
    # once the authors' index appears, it is the one used (and the preparation is redone for it)
    authors = plant_authors_layout(tmp_path / "other")["image_root"] / "lidar2image_ndx.pickle"
    shutil.copy(authors, info["image_root"] / "lidar2image_ndx.pickle")
    assert not bench.is_prepared()
    assert bench.prepare(progress=False)["lidar2image"]["source"] == "existing"
    assert bench.files().lidar2image == str((info["image_root"] / "lidar2image_ndx.pickle").resolve())
    assert (info["image_root"] / "lidar2image_ndx.pickle").read_bytes() == authors.read_bytes()


def test_an_existing_index_missing_entries_is_refused_not_rewritten(tmp_path):
    info = plant_authors_layout(tmp_path)
    path = info["image_root"] / "lidar2image_ndx.pickle"
    index = pickle.loads(path.read_bytes())
    dropped = sorted(index)[0]
    del index[dropped]
    path.write_bytes(pickle.dumps(index))
    before = snapshot(info["root"], info["image_root"])
    with pytest.raises(ValueError, match=rf"lidar2image_ndx\.pickle: no images for 1 of the .* \(e\.g\. {dropped}\)"):
        _bench(info, tmp_path / "prepared").prepare(progress=False)
    assert snapshot(info["root"], info["image_root"]) == before
    assert not (tmp_path / "prepared").exists()


def test_a_moved_dataset_is_recognised_not_reprepared(tmp_path):
    """Before: the manifest stored absolute paths, so a moved dataset was prepared again (over its
    files). After: same configuration and source fingerprints -> prepared, nothing rewritten."""
    info = plant_authors_layout(tmp_path / "a")
    prepared = tmp_path / "prepared"
    bench = _bench(info, prepared)
    bench.prepare(progress=False)
    stamps = {p.name: p.stat().st_mtime_ns for p in prepared.iterdir()}
    shutil.move(tmp_path / "a", tmp_path / "b")
    moved = {
        **info,
        "root": tmp_path / "b" / "benchmark_datasets",
        "image_root": tmp_path / "b" / "benchmark_datasets" / "images",
    }
    bench2 = _bench(moved, prepared)
    assert bench2.is_prepared()
    bench2.prepare(progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in prepared.iterdir()} == stamps
    assert bench2.files().cloud_root == str(moved["root"].resolve())
    tuples = load_training_tuples(bench2.files().train_tuples)
    assert (Path(bench2.files().cloud_root) / tuples[0].rel_scan_filepath).is_file()
    # a copy of it elsewhere is the same dataset too
    shutil.copytree(tmp_path / "b", tmp_path / "c")
    copied = {
        **info,
        "root": tmp_path / "c" / "benchmark_datasets",
        "image_root": tmp_path / "c" / "benchmark_datasets" / "images",
    }
    assert _bench(copied, prepared).is_prepared()
    # a changed source (one location CSV) is not the same dataset any more
    csv = moved["root"] / "oxford" / info["runs"][0] / "pointcloud_locations_20m.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(lines[:-1]) + "\n")
    assert not bench2.is_prepared()


def test_outputs_of_the_earlier_layout_are_rebuilt_in_place(tmp_path):
    """A folder prepared by the earlier code (manifest without a file list, e.g. data/synthetic): its
    files are the suite's own and are rebuilt there."""
    info = plant_authors_layout(tmp_path, with_index=False)
    prepared = tmp_path / "prepared"
    prepared.mkdir()
    (prepared / "training_queries_baseline.pickle").write_bytes(b"old")
    (prepared / MANIFEST).write_text(json.dumps({"spec": {"root": str(info["root"])}, "summary": {}}))
    bench = _bench(info, prepared)
    bench.prepare(progress=False)
    assert bench.is_prepared()
    assert len(load_training_tuples(prepared / "training_queries_baseline.pickle")) > 0
    db, q = load_evaluation_sets(*[getattr(bench.files().eval_sets["test"], k) for k in ("database", "query")])
    assert len(db) == len(q) == len(info["runs"])


def test_in_a_generated_dataset_every_prepared_file_is_the_suites_own(tmp_path):
    """The synthetic benchmark's folder (synthetic.json) is the suite's: a lidar->image index there is
    rebuilt with the dataset, never frozen as a source; elsewhere the same file is a source."""
    from minklocpp.data.benchmark import SyntheticBenchmark

    class _Generated:  # the generator's contract: the dataset in root is complete
        def is_complete(self, root, image_root) -> bool:  # noqa: ANN001
            return True

    info = plant_authors_layout(tmp_path, with_index=False)
    (info["root"] / "synthetic.json").write_text("{}")
    stale = info["root"] / "lidar2image_ndx.pickle"
    stale.write_bytes(pickle.dumps({1: [2]}))
    index = str(stale)
    synthetic = SyntheticBenchmark(_Generated(), _bench(info, info["root"], index_path=index))
    for name in (
        "training_queries_baseline.pickle",
        "oxford_evaluation_database.pickle",
        "oxford_evaluation_query.pickle",
    ):
        (info["root"] / name).unlink()  # the authors' files are not part of a generated dataset
    assert synthetic.prepare(progress=False)["prepared"]["lidar2image"]["source"] == "built"
    assert pickle.loads(stale.read_bytes()) != {1: [2]}
    other = tmp_path / "plain"
    shutil.copytree(info["root"], other)
    (other / "synthetic.json").unlink()
    (other / MANIFEST).unlink()
    (other / "lidar2image_ndx.pickle").write_bytes(pickle.dumps({1: [2]}))
    plain = _bench(
        {**info, "root": other, "image_root": other / "images"},
        tmp_path / "p2",
        index_path=str(other / "lidar2image_ndx.pickle"),
    )
    with pytest.raises(ValueError, match=r"lidar2image_ndx\.pickle: no images for"):
        plain.prepare(progress=False)
