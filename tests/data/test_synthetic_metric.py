"""The synthetic town's metric files: written beside a generated dataset without changing a byte of it, one row per
evaluation submap, and the chain normalised cloud -> metres -> map frame is right: the same place seen by two
traversals lands on the same world points, and a layout's elements get their rows (None where a row is missing)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from minklocpp.data.formats import DataFormatError, read_cloud_bin, read_locations_csv
from minklocpp.data.layout import EvalLayout
from minklocpp.data.metric import METRIC_CSV, MetricFiles, NominalMetric, read_metric_csv
from minklocpp.data.synthetic import EVAL_CSV, EVAL_FOLDER
from minklocpp.data.synthetic.metric import GeneratedMetric, main, write_metric_files
from minklocpp.verification.se3 import transform_points, world_pose
from test_synthetic import digest, tiny


@pytest.fixture(scope="module")
def generated(tmp_path_factory) -> tuple[Path, dict, dict]:
    root = tmp_path_factory.mktemp("metric") / "benchmark"
    tiny().generate(root, root.parent / "images", progress=False)
    before = digest(root)
    write_metric_files(root)
    return root, before, digest(root)


def world_cloud(root: Path, run: str, ts: int) -> np.ndarray:
    table = read_metric_csv(root / "oxford" / run / METRIC_CSV)
    m = table.row(int(np.flatnonzero(table.timestamps == ts)[0]))
    cloud = read_cloud_bin(root / "oxford" / run / EVAL_FOLDER / f"{ts}.bin", num_points=None)
    return transform_points(world_pose(m.northing, m.easting, m.heading), m.to_metric(cloud))


def test_metric_files_leave_the_dataset_byte_identical(generated):
    root, before, after = generated
    new = {k for k in after if k not in before}
    assert all(after[k] == v for k, v in before.items())
    runs = json.loads((root / "synthetic.json").read_text())["summary"]["runs"]
    assert new == {f"oxford/{r['name']}/{METRIC_CSV}" for r in runs}
    for r in runs:
        table = read_metric_csv(root / "oxford" / r["name"] / METRIC_CSV)
        locs = read_locations_csv(root / "oxford" / r["name"] / EVAL_CSV)
        assert table.timestamps.tolist() == locs.timestamps.tolist() and len(table.timestamps) == r[EVAL_FOLDER]
        assert table.negated.all() and (table.metres_per_unit > 1.0).all()
        # the recorded positions are the true ones plus the GPS error (about a metre)
        assert np.median(np.hypot(table.northing - locs.northing, table.easting - locs.easting)) < 3.0
    assert write_metric_files(root) == []  # nothing left to write


def test_two_traversals_of_one_place_meet_in_the_map_frame(generated):
    root, _, _ = generated
    runs = sorted(p.name for p in (root / "oxford").iterdir())
    a, b = (read_metric_csv(root / "oxford" / r / METRIC_CSV) for r in runs[:2])
    d = np.hypot(a.northing[:, None] - b.northing[None], a.easting[:, None] - b.easting[None])
    i, j = np.unravel_index(np.argmin(d), d.shape)
    assert d[i, j] < 8.0
    pa, pb = world_cloud(root, runs[0], int(a.timestamps[i])), world_cloud(root, runs[1], int(b.timestamps[j]))
    near = cKDTree(pb).query(pa)[0]
    assert np.median(near) < 0.6  # the same façades, metres apart in each submap's own frame


def test_layout_rows_and_missing_data(generated, tmp_path):
    root, _, _ = generated
    run = sorted(p.name for p in (root / "oxford").iterdir())[0]
    ts = read_metric_csv(root / "oxford" / run / METRIC_CSV).timestamps
    rel = [f"oxford/{run}/{EVAL_FOLDER}/{t}.bin" for t in ts[:3]] + [f"oxford/{run}/{EVAL_FOLDER}/123.bin"]
    pos = np.c_[np.arange(4) * 10.0, np.zeros(4)]
    layout = EvalLayout.from_positions(np.zeros(4, dtype=np.int64), pos, np.zeros(4, bool), rel_paths=rel, num_runs=1)
    rows = GeneratedMetric(str(root)).metric(layout)
    assert [r is None for r in rows] == [False, False, False, True]
    assert MetricFiles(str(root)).metric(layout)[0].metres_per_unit == rows[0].metres_per_unit
    with pytest.raises(DataFormatError, match="no metric file"):
        MetricFiles(str(tmp_path)).metric(layout)
    nominal = NominalMetric(metres_per_unit=20.0).metric(layout)
    assert all(m.nominal and m.metres_per_unit == 20.0 for m in nominal)
    assert nominal[1].heading == pytest.approx(np.pi / 2)  # moving north: heading 90 degrees from east


def test_a_dataset_this_code_did_not_generate_is_refused(generated, tmp_path, capsys):
    root, _, _ = generated
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    run = sorted(p.name for p in (copy / "oxford").iterdir())[0]
    (copy / "oxford" / run / METRIC_CSV).unlink()
    first = sorted((copy / "oxford" / run / EVAL_FOLDER).iterdir())[0]
    cloud = read_cloud_bin(first, num_points=None)
    first.write_bytes((cloud * 1.01).astype("<f8").tobytes())
    assert main([str(copy)]) == 1
    assert "differs from what the manifest's config generates" in capsys.readouterr().err
    assert not (copy / "oxford" / run / METRIC_CSV).exists()
