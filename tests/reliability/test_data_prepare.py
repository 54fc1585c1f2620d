"""Sources are read-only: prepare writes into a prepared folder of its own, atomically, only after
every check passed, builds lidar2image_ndx.pickle only if missing, and recognises a moved dataset."""

from __future__ import annotations

import json
import pickle
import shutil
from pathlib import Path

import pytest

from data_layout import data_overrides, oxford_pickles_overrides, plant_authors_layout, snapshot
from minklocpp.data.benchmark import PNVBenchmark, SourceFileError
from minklocpp.data.benchmark.base import MANIFEST
from minklocpp.data.tuples import load_evaluation_sets, load_training_tuples
from tinydata import TEST_REGIONS, VAL_REGIONS
from tinyrun import run_hydra_main, run_script


def _bench(info: dict, prepared: Path, **kw) -> PNVBenchmark:
    return PNVBenchmark(root=str(info["root"]), image_root=str(info["image_root"]), prepared_dir=str(prepared),
                        test_regions=TEST_REGIONS, val_regions=VAL_REGIONS, **kw)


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
    assert sorted(manifest["outputs"]) == sorted(["training_queries_baseline.pickle", "val_queries_baseline.pickle",
                                                  "oxford_evaluation_database.pickle", "oxford_evaluation_query.pickle",
                                                  "oxford_val_evaluation_database.pickle", "oxford_val_evaluation_query.pickle"])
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
        cfg = compose("train", overrides=oxford_pickles_overrides(info, tmp_path) + ["callbacks.checkpoint.monitor=null"])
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
    moved = {**info, "root": tmp_path / "b" / "benchmark_datasets", "image_root": tmp_path / "b" / "benchmark_datasets" / "images"}
    bench2 = _bench(moved, prepared)
    assert bench2.is_prepared()
    bench2.prepare(progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in prepared.iterdir()} == stamps
    assert bench2.files().cloud_root == str(moved["root"].resolve())
    tuples = load_training_tuples(bench2.files().train_tuples)
    assert (Path(bench2.files().cloud_root) / tuples[0].rel_scan_filepath).is_file()
    # a copy of it elsewhere is the same dataset too
    shutil.copytree(tmp_path / "b", tmp_path / "c")
    copied = {**info, "root": tmp_path / "c" / "benchmark_datasets", "image_root": tmp_path / "c" / "benchmark_datasets" / "images"}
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
    for name in ("training_queries_baseline.pickle", "oxford_evaluation_database.pickle", "oxford_evaluation_query.pickle"):
        (info["root"] / name).unlink()  # the authors' files are not part of a generated dataset
    assert synthetic.prepare(progress=False)["prepared"]["lidar2image"]["source"] == "built"
    assert pickle.loads(stale.read_bytes()) != {1: [2]}
    other = tmp_path / "plain"
    shutil.copytree(info["root"], other)
    (other / "synthetic.json").unlink()
    (other / MANIFEST).unlink()
    (other / "lidar2image_ndx.pickle").write_bytes(pickle.dumps({1: [2]}))
    plain = _bench({**info, "root": other, "image_root": other / "images"}, tmp_path / "p2", index_path=str(other / "lidar2image_ndx.pickle"))
    with pytest.raises(ValueError, match=r"lidar2image_ndx\.pickle: no images for"):
        plain.prepare(progress=False)
