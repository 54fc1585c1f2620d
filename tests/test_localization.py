"""Place index round trip and refusals; index.py / localize.py on a trained test run; robustness in eval.py."""

from __future__ import annotations

import json

import numpy as np
import pytest

from minklocpp.data.formats import DataFormatError
from minklocpp.localization import ExactIndex, HNSWIndex, IndexMismatchError, IVFIndex, PlaceIndex
from tinyrun import run_main, run_script


def _db(n: int = 300, seed: int = 0):
    r = np.random.default_rng(seed)
    vecs = {"fused": r.normal(size=(n, 16)).astype(np.float32), "cloud": r.normal(size=(n, 8)).astype(np.float32)}
    return (
        vecs,
        r.normal(size=(n, 2)) * 100,
        np.array([f"run{i % 3}" for i in range(n)]),
        np.array([f"f/{i}.bin" for i in range(n)]),
    )


@pytest.mark.parametrize("kind", [ExactIndex(), IVFIndex(nlist=4, nprobe=4), HNSWIndex(m=8)])
def test_index_save_load_round_trip(tmp_path, kind):
    vecs, pos, runs, rel = _db()
    idx = PlaceIndex.build(vecs, pos, runs, rel, kind, {"model_fingerprint": "abc"})
    q = vecs["fused"][:20] + 0.01
    d0, i0 = idx.search("fused", q, 5)
    out = idx.save(tmp_path / "ix")
    back = PlaceIndex.load(out, expect_fingerprint="abc", expect_dims={"fused": 16, "cloud": 8})
    d1, i1 = back.search("fused", q, 5)
    assert np.array_equal(i0, i1) and np.allclose(d0, d1)
    assert np.array_equal(back.positions, pos) and list(back.runs) == list(runs) and list(back.rel_paths) == list(rel)
    assert back.meta["index_type"]["type"] == type(kind).__name__
    if isinstance(kind, ExactIndex):
        assert np.array_equal(i0[:, 0], np.arange(20))  # each query's own vector is nearest
    idx.save(tmp_path / "ix")  # replacing an existing index leaves no temporary folders
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ix"]


def test_index_refuses_another_model_or_size_and_bad_input(tmp_path):
    vecs, pos, runs, rel = _db()
    PlaceIndex.build(vecs, pos, runs, rel, meta={"model_fingerprint": "abc"}).save(tmp_path / "ix")
    with pytest.raises(IndexMismatchError, match="another model"):
        PlaceIndex.load(tmp_path / "ix", expect_fingerprint="xyz")
    with pytest.raises(IndexMismatchError, match="size 16"):
        PlaceIndex.load(tmp_path / "ix", expect_dims={"fused": 256})
    idx = PlaceIndex.load(tmp_path / "ix")
    with pytest.raises(IndexMismatchError, match="size 4"):
        idx.search("fused", np.zeros((1, 4)))
    with pytest.raises(ValueError, match="empty database"):
        PlaceIndex.build({"fused": np.zeros((0, 16), np.float32)}, np.zeros((0, 2)), [], [])
    with pytest.raises(ValueError, match="NaN"):
        PlaceIndex.build({"fused": np.full((3, 4), np.nan, np.float32)}, np.zeros((3, 2)), [0, 1, 2], ["a", "b", "c"])
    with pytest.raises(DataFormatError, match="not a place index"):
        PlaceIndex.load(tmp_path)


@pytest.fixture(scope="module")
def built_index(trained_index):
    return trained_index  # index.py of the trained run (tests/conftest.py), shared with tests/reliability


def test_localize_finds_the_true_place_for_a_clean_query(built_index, tiny_pnv, trained_run):
    from minklocpp.data.formats import read_cloud_bin, read_image
    from minklocpp.localization import Localizer
    from minklocpp.reporting.runs import load_run
    from minklocpp.tasks.common import run_datamodule

    out, ckpt = built_index
    loc = Localizer.load(out)
    run = load_run(trained_run[1])
    d = run.descriptors
    dm = run_datamodule(run)
    from minklocpp.data.datasets import Element

    q = int(np.flatnonzero(d["is_query"] & (d["run"] == 1))[0])
    el = Element(str(d["rel_path"][q]), tuple(d["position"][q]))
    cloud = read_cloud_bin(tiny_pnv["root"] / el.rel_path, None)
    image = read_image(dm._images.candidates(el)[0])
    # the database of another run: drop the query's own run from the index
    keep = loc.index.runs != el.run
    others = PlaceIndex.build(
        {k: v[keep] for k, v in loc.index.vectors.items()},
        loc.index.positions[keep],
        loc.index.runs[keep],
        loc.index.rel_paths[keep],
        ExactIndex(),
        loc.index.meta,
    )
    loc_other = Localizer(loc.net, others, loc.pipeline)
    for kwargs, used in (
        ({"cloud": cloud, "image": image}, "fused"),
        ({"cloud": cloud}, "cloud"),
        ({"image": image}, "image"),
    ):
        res = loc_other.localize(k=3, **kwargs)
        assert res.used == used
        assert np.hypot(*(np.array(res.position) - d["position"][q])) <= 25.0, (used, res)
        assert res.matches[0].run != el.run and [m.rank for m in res.matches] == [1, 2, 3]
    # through the CLI, with files: the query is itself in the full index
    path = tiny_pnv["root"] / el.rel_path
    proc = run_script("localize.py", ["--index", str(out), "--cloud", str(path), "--json", "-k", "2"])
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (
        doc["used"] == "cloud" and doc["matches"][0]["rel_path"] == el.rel_path and doc["matches"][0]["distance"] < 1e-3
    )


def test_localizer_runs_the_onnx_export(built_index, tiny_pnv, trained_run):
    """src/export.py of the trained run, then Localizer.load(..., runtime="onnx"): the same descriptors
    (within 1e-4) and matches as the PyTorch network, and an export of another model is refused."""
    from minklocpp.data.formats import read_cloud_bin
    from minklocpp.localization import Localizer

    tmp, run, _ = trained_run
    out, ckpt = built_index
    proc = run_script(
        "export.py", [f"ckpt_path={run / ckpt}", f"paths.log_dir={tmp / 'logs'}", f"hydra.run.dir={tmp / 'export_run'}"]
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert (run / "export" / "onnx" / "manifest.json").is_file()
    eager, onnx = Localizer.load(out), Localizer.load(out, runtime="onnx")
    cloud = read_cloud_bin(tiny_pnv["root"] / str(eager.index.rel_paths[0]), None)
    image = np.random.default_rng(0).integers(0, 256, (24, 32, 3), dtype=np.uint8)
    for kwargs in ({"cloud": cloud, "image": image}, {"cloud": cloud}, {"image": image}):
        (u0, d0), (u1, d1) = eager.describe(**kwargs), onnx.describe(**kwargs)
        assert u0 == u1 and d0.shape == d1.shape and np.abs(d0 - d1).max() <= 1e-4
        r0, r1 = eager.localize(k=3, **kwargs), onnx.localize(k=3, **kwargs)
        assert [m.rel_path for m in r0.matches] == [m.rel_path for m in r1.matches]
    manifest = json.loads((run / "export" / "onnx" / "manifest.json").read_text())
    manifest["model_fingerprint"] = "0" * 64
    other = tmp / "other_export"
    other.mkdir()
    for p in (run / "export" / "onnx").iterdir():
        (other / p.name).write_bytes(p.read_bytes())
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(IndexMismatchError, match="another model"):
        Localizer.load(out, runtime="onnx", export_dir=other)


def test_localize_rejects_bad_queries_and_foreign_indexes(built_index, tmp_path):
    out, _ = built_index
    bad = tmp_path / "bad.bin"
    bad.write_bytes(b"\x00" * 20)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros((10, 2)))
    far = tmp_path / "far.npy"
    np.save(far, np.full((10, 3), 5.0))
    for args, msg in (
        (["--cloud", str(bad)], "multiple of 3"),
        (["--cloud", str(wrong)], r"\(N, 3\)"),
        (["--cloud", str(far)], "outside"),
        (["--cloud", str(tmp_path / "nope.bin")], "not found"),
        (["--image", str(bad)], "cannot read image"),
    ):
        proc = run_main("localize.py", ["--index", str(out)] + args)  # in-process; the clean query above runs the CLI
        assert proc.returncode == 1 and "localize:" in proc.stderr, (args, proc.stderr)
        assert __import__("re").search(msg, proc.stderr), (msg, proc.stderr)
    # an index whose fingerprint is not the model's
    meta = json.loads((out / "meta.json").read_text())
    foreign = tmp_path / "foreign"
    import shutil

    shutil.copytree(out, foreign)
    meta["model_fingerprint"] = "0" * 64
    (foreign / "meta.json").write_text(json.dumps(meta))
    proc = run_main("localize.py", ["--index", str(foreign), "--cloud", str(far)])
    assert proc.returncode == 1 and "another model" in proc.stderr


def test_eval_robustness_table_and_fallback(robust_eval):
    out, proc = robust_eval  # eval.py eval.corruptions=[all] of the trained run (tests/conftest.py)
    doc = json.loads((out / "results.json").read_text())
    rows = {r["corruption"]: r for r in doc["robustness"]}
    assert set(rows) == {
        "image_missing",
        "image_black",
        "image_dark",
        "image_noise",
        "image_blur",
        "cloud_missing",
        "point_dropout_25",
        "point_dropout_50",
        "point_dropout_75",
        "point_noise",
        "occluding_block",
        "yaw_30",
        "yaw_90",
        "yaw_180",
        "yaw_random",
    }
    # a yaw turn leaves the image descriptor's result unchanged
    assert rows["yaw_90"]["image"]["ar1"] == pytest.approx(doc["image"]["ar1"], abs=1e-9)
    # a missing sensor: the fused model answers with the other one, exactly its clean result
    assert rows["image_missing"]["fused"]["used"] == "cloud" and rows["image_missing"]["image"]["ar1"] is None
    assert rows["image_missing"]["fused"]["ar1"] == pytest.approx(doc["cloud"]["ar1"], abs=1e-9)
    assert rows["cloud_missing"]["fused"]["used"] == "image" and rows["cloud_missing"]["cloud"]["ar1"] is None
    assert rows["cloud_missing"]["fused"]["ar1"] == pytest.approx(doc["image"]["ar1"], abs=1e-9)
    # an image corruption leaves the cloud descriptor's result unchanged
    assert rows["image_black"]["cloud"]["ar1"] == pytest.approx(doc["cloud"]["ar1"], abs=1e-9)
    assert rows["point_noise"]["fused"]["used"] == "fused"
    assert "Degraded queries" in proc.stdout and "image_missing" in proc.stdout
