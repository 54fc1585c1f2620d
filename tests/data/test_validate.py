"""validate.py finds every planted fault in a corrupted copy of a generated dataset; bad elements
during loading raise an error naming the file, or are skipped and counted. On the authors' layout: files
prepare will build are info (exit 0); evaluation pickles are checked as the protocol reads them, naming the
file; each problem once; a note when images are not checked."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from data_layout import data_overrides, oxford_pickles_overrides, plant_authors_layout
from minklocpp.data.benchmark import PNVBenchmark
from minklocpp.data.formats import DataFormatError, read_lidar2image_index, write_cloud_bin
from minklocpp.data.validate import validate_benchmark
from tinydata import TEST_REGIONS, VAL_REGIONS, write_tiny_pnv
from tinyrun import run_hydra_main, run_script, tiny_overrides


def _bench(root: Path) -> PNVBenchmark:
    return PNVBenchmark(
        root=str(root), image_root=str(root / "images"), test_regions=TEST_REGIONS, val_regions=VAL_REGIONS
    )


@pytest.fixture
def corrupted(tmp_path):
    """A freshly generated and prepared tiny dataset with one planted fault of each kind."""
    info = write_tiny_pnv(tmp_path / "ds", num_points=4096)
    root = info["root"]
    # the authors' layout: images/lidar2image_ndx.pickle exists (used as it is, so a lost image is a fault)
    scratch = PNVBenchmark(
        root=str(root),
        image_root=str(root / "images"),
        prepared_dir=str(tmp_path / "scratch"),
        test_regions=TEST_REGIONS,
        val_regions=VAL_REGIONS,
    )
    scratch.prepare(progress=False)
    (root / "images" / "lidar2image_ndx.pickle").write_bytes(Path(scratch.files().lidar2image).read_bytes())
    bench = _bench(root)
    bench.prepare(progress=False)
    assert bench.files().lidar2image == str((root / "images" / "lidar2image_ndx.pickle").resolve())
    assert not validate_benchmark(bench, progress=False).errors  # clean before corruption
    run0, run1, run2 = info["runs"]
    train = sorted((root / "oxford" / run0 / "pointcloud_20m_10overlap").glob("*.bin"))
    evals = sorted((root / "oxford" / run1 / "pointcloud_20m").glob("*.bin"))
    faults = {}
    # .bin of the wrong size
    train[0].write_bytes(train[0].read_bytes()[:-24])
    faults["size"] = train[0]
    # NaN coordinates
    pts = np.fromfile(train[1]).reshape(-1, 3)
    pts[5] = np.nan
    write_cloud_bin(train[1], pts)
    faults["nan"] = train[1]
    # out-of-range coordinates
    pts = np.fromfile(train[2]).reshape(-1, 3)
    pts[7] = [3.0, 0.0, 0.0]
    write_cloud_bin(train[2], pts)
    faults["range"] = train[2]
    # an empty cloud (all points at the origin)
    write_cloud_bin(train[3], np.zeros((4096, 3)))
    faults["empty"] = train[3]
    # images: missing, grayscale, RGBA, wrongly sized, unreadable
    index = read_lidar2image_index(bench.files().lidar2image)
    ts = int(evals[0].stem)
    imgs = [root / "images" / run1 / f"{t}.png" for t in index[ts][:5]]
    imgs[0].unlink()
    faults["missing_image"] = imgs[0]
    Image.open(imgs[1]).convert("L").save(imgs[1])
    faults["gray"] = imgs[1]
    Image.open(imgs[2]).convert("RGBA").save(imgs[2])
    faults["rgba"] = imgs[2]
    Image.open(imgs[3]).resize((10, 7)).save(imgs[3])
    faults["small"] = imgs[3]
    imgs[4].write_bytes(b"not a png")
    faults["unreadable"] = imgs[4]
    # an evaluation set referencing a missing file, and a query without positives
    files = bench.files()
    evals[-1].unlink()
    faults["missing_cloud"] = evals[-1]
    q = pickle.loads(Path(files.eval_sets["test"].query).read_bytes())
    for m in [k for k in q[2][0] if isinstance(k, int)]:
        q[2][0][m] = []
    faults["no_positives"] = q[2][0]["query"]
    Path(files.eval_sets["test"].query).write_bytes(pickle.dumps(q))
    # a tuple pickle with a missing key
    tuples = pickle.loads(Path(files.val_tuples).read_bytes())
    del tuples[0].__dict__["positives"]
    Path(files.val_tuples).write_bytes(pickle.dumps(tuples))
    faults["missing_key"] = files.val_tuples
    return info, bench, faults


def test_validate_reports_every_planted_fault(corrupted):
    info, bench, faults = corrupted
    report = validate_benchmark(bench, progress=False)
    lines = [str(p) for p in report.errors]
    text = "\n".join(lines)

    def reported(path, *words):
        hits = [ln for ln in lines if str(path) in ln and all(w in ln for w in words)]
        assert hits, f"no error line for {path} {words}:\n{text}"

    reported(faults["size"], "bytes")
    reported(faults["nan"], "NaN")
    reported(faults["range"], "outside [-1, 1]")
    reported(faults["empty"], "coincide")
    reported(faults["missing_image"], "missing")
    reported(faults["gray"], "grayscale")
    reported(faults["rgba"], "RGBA")
    reported(faults["small"], "7x10")
    reported(faults["unreadable"], "unreadable")
    reported(faults["missing_cloud"], "missing")
    reported(faults["no_positives"].split("/")[-1], "no true neighbour")
    reported(faults["missing_key"], "positives")


def test_validate_script_exits_nonzero_and_names_files(corrupted, tmp_path):
    info, bench, faults = corrupted
    ov = [
        o
        for o in tiny_overrides(info, tmp_path, data_only=True)
        if not o.startswith(("data.prepared_dir", "data.benchmark.index_path"))
    ]
    proc = run_hydra_main("validate.py", ov)  # in-process (exit code and report)
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert str(faults["nan"]) in proc.stdout and "errors" in proc.stdout.splitlines()[-1]


def test_validate_script_passes_a_clean_dataset(tiny_pnv, tmp_path):
    proc = run_script("validate.py", tiny_overrides(tiny_pnv, tmp_path, data_only=True))
    # not prepared yet into tmp_path: only the raw layout is checked, with a warning
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "0 errors" in proc.stdout


def _loader_dataset(info, tmp_path, skip_bad: bool):
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig

    from tinydata import CONF
    from minklocpp.tasks.common import build_datamodule

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        overrides = tiny_overrides(info, tmp_path) + [
            f"paths.output_dir={tmp_path}",
            f"data.loader.skip_bad={str(skip_bad).lower()}",
        ]
        cfg = compose("train", overrides=overrides, return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    dm = build_datamodule(cfg)
    dm.prepare_data()
    dm.setup()
    return dm


def test_bad_element_during_training_names_the_file_or_is_skipped(tmp_path):
    info = write_tiny_pnv(tmp_path / "ds")
    dm = _loader_dataset(info, tmp_path / "a", skip_bad=False)
    bad = Path(dm.files.cloud_root) / dm.train_tuples[0].rel_scan_filepath
    bad.write_bytes(b"\x00" * 10)
    loader = dm.train_dataloader()
    with pytest.raises(DataFormatError, match=str(bad.name)):
        for _ in loader:
            pass
    dm2 = _loader_dataset(info, tmp_path / "b", skip_bad=True)
    skipped = sum(b.num_skipped for b in dm2.train_dataloader())
    assert skipped >= 1


# --------------------------------------------------------------------------- the authors' layout
# (in-process: validate.py only reads; its command line runs above)


def _lines(proc, severity: str) -> list[str]:
    return [ln for ln in proc.stdout.splitlines() if ln.startswith(severity)]


def test_untouched_authors_folder_is_valid_and_prepare_outputs_are_info(tmp_path):
    """Before: exit 1 for the validation pickle that prepare.py would create. After: exit 0, each
    file prepare would write is an INFO line, 0 errors."""
    info = plant_authors_layout(tmp_path)
    proc = run_hydra_main("validate.py", data_overrides(info, tmp_path))
    assert proc.returncode == 0, proc.stdout[-3000:]
    built = [ln for ln in _lines(proc, "INFO") if "will be built by prepare.py" in ln]
    assert any("val_queries_baseline.pickle" in ln for ln in built)
    assert any("oxford_val_evaluation_query.pickle" in ln for ln in built)
    assert _lines(proc, "ERROR") == []
    assert " 0 errors" in proc.stdout.splitlines()[-1]


def test_evaluation_query_keys_out_of_order_are_an_error_naming_the_file(tmp_path):
    """Before: accepted by validate.py, then refused by training without the file's name."""
    info = plant_authors_layout(tmp_path)
    q = pickle.loads((info["root"] / "oxford_evaluation_query.pickle").read_bytes())
    q[1] = {k: q[1][k] for k in [1, 0] + list(range(2, len(q[1])))}
    bad = tmp_path / "query_out_of_order.pickle"
    bad.write_bytes(pickle.dumps(q))
    proc = run_hydra_main("validate.py", oxford_pickles_overrides(info, tmp_path, test_query=str(bad)))
    assert proc.returncode == 1
    errors = _lines(proc, "ERROR")
    assert (
        len(errors) == 1
        and str(bad) in errors[0]
        and "run 1: keys must be 0.." in errors[0]
        and "found key 1 at position 0" in errors[0]
    )


def test_neighbour_index_out_of_range_is_an_error_naming_the_file(tmp_path):
    info = plant_authors_layout(tmp_path)
    q = pickle.loads((info["root"] / "oxford_evaluation_query.pickle").read_bytes())
    q[0][0][1] = [999]
    bad = tmp_path / "query_bad_index.pickle"
    bad.write_bytes(pickle.dumps(q))
    proc = run_hydra_main("validate.py", oxford_pickles_overrides(info, tmp_path, test_query=str(bad)))
    assert proc.returncode == 1
    errors = _lines(proc, "ERROR")
    assert len(errors) == 1 and str(bad) in errors[0] and "[999] outside run 1" in errors[0]


def test_a_bad_cloud_is_reported_once(tmp_path):
    """Before: reported by the raw scan and again as referenced by the tuples."""
    info = plant_authors_layout(tmp_path)
    run = info["runs"][0]
    bad = sorted((info["root"] / "oxford" / run / "pointcloud_20m_10overlap").glob("*.bin"))[3]
    bad.write_bytes(bad.read_bytes()[:-24])
    missing = sorted((info["root"] / "oxford" / run / "pointcloud_20m").glob("*.bin"))[0]
    missing.unlink()
    proc = run_hydra_main("validate.py", data_overrides(info, tmp_path))
    assert proc.returncode == 1
    assert [ln for ln in _lines(proc, "ERROR") if str(bad) in ln] == [
        f"ERROR   {bad}: {64 * 24 - 24} bytes, expected {64 * 24} (64 x 3 float64)"
    ]
    assert len([ln for ln in _lines(proc, "ERROR") if str(missing) in ln]) == 1
    assert len(_lines(proc, "ERROR")) == 2


def test_without_image_root_validate_says_images_are_not_checked(tmp_path):
    info = plant_authors_layout(tmp_path)
    ov = [o for o in data_overrides(info, tmp_path) if not o.startswith("data.image_root")] + ["data.image_root=null"]
    proc = run_hydra_main("validate.py", ov)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert any(
        "data.image_root: not set: images and the lidar->image index are not checked" in ln
        for ln in _lines(proc, "INFO")
    )
    assert "images" not in proc.stdout.splitlines()[-1].split(":")[0]
