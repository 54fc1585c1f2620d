"""validate.py: files prepare will build are info (exit 0); evaluation pickles are checked as the
protocol reads them, naming the file; each problem once; a note when images are not checked."""

from __future__ import annotations

import pickle

from data_layout import data_overrides, oxford_pickles_overrides, plant_authors_layout
from tinyrun import run_hydra_main  # in-process: validate.py reads only (tests/data run it as a command)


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
    assert len(errors) == 1 and str(bad) in errors[0] and "run 1: keys must be 0.." in errors[0] and "found key 1 at position 0" in errors[0]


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
    assert [ln for ln in _lines(proc, "ERROR") if str(bad) in ln] == [f"ERROR   {bad}: {64 * 24 - 24} bytes, expected {64 * 24} (64 x 3 float64)"]
    assert len([ln for ln in _lines(proc, "ERROR") if str(missing) in ln]) == 1
    assert len(_lines(proc, "ERROR")) == 2


def test_without_image_root_validate_says_images_are_not_checked(tmp_path):
    info = plant_authors_layout(tmp_path)
    ov = [o for o in data_overrides(info, tmp_path) if not o.startswith("data.image_root")] + ["data.image_root=null"]
    proc = run_hydra_main("validate.py", ov)
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert any("data.image_root: not set: images and the lidar->image index are not checked" in ln for ln in _lines(proc, "INFO"))
    assert "images" not in proc.stdout.splitlines()[-1].split(":")[0]
