"""Metric and cylindrical quantisers: cells against hand-computed values, the spec whitelist, and a
data=custom run (metric submaps) trained, evaluated and localised with cylindrical cells."""

from __future__ import annotations

import json

import numpy as np
import pytest

from customdata import write_two_runs
from minklocpp.data.datasets import Collate
from minklocpp.data.quantize import CylindricalQuantizer, MetricVoxelQuantizer, quantizer_from_spec, spec_of
from tinyrun import run_hydra_main, run_main, run_script


def test_cylindrical_cells_by_hand():
    q = CylindricalQuantizer(radial_m=1.0, angular_deg=90.0, height_m=0.5, scale_m=10.0)
    # stored points are metres / 10: (5 m, 0, 0.2 m), (0, 2.5 m, -0.7 m), (-3 m, -0.001 m, 0), and a duplicate cell
    pts = np.array([[0.5, 0.0, 0.02], [0.0, 0.25, -0.07], [-0.3, -0.0001, 0.0], [0.52, 0.001, 0.03]])
    cells = q(pts)
    # azimuth in 90-degree sectors counted from -180 deg: 0 deg -> sector 2, +90 deg -> 3, -179.98 deg -> 0
    assert cells.tolist() == sorted([[5, 2, 0], [2, 3, -2], [3, 0, 0]])
    assert cells.dtype == np.int32


def test_metric_voxels_are_metres_whatever_the_scale():
    pts_m = np.array([[0.05, 0.0, 0.0], [0.15, 0.0, 0.0], [1.05, -0.05, 0.3]])
    for scale in (10.0, 50.0):
        assert MetricVoxelQuantizer(voxel_m=0.1, scale_m=scale)(pts_m / scale).tolist() == [
            [0, 0, 0],
            [1, 0, 0],
            [10, -1, 3],
        ]


def test_collate_uses_the_quantizer():
    q = CylindricalQuantizer(scale_m=20.0)
    cloud = np.random.default_rng(0).uniform(-1, 1, (50, 3)).astype(np.float32)
    batch = Collate(0.01, quantizer=q)([{"id": 0, "position": (0.0, 0.0), "cloud": cloud}])
    np.testing.assert_array_equal(batch.coords[:, 1:].numpy(), q(cloud))


def test_spec_round_trip_and_whitelist():
    q = CylindricalQuantizer(0.3, 2.0, 0.2, 40.0)
    assert quantizer_from_spec(spec_of(q)) == q and quantizer_from_spec(None) is None
    with pytest.raises(ValueError, match="'os.system' is not one of"):
        quantizer_from_spec({"_target_": "os.system", "command": "true"})
    with pytest.raises(ValueError, match="unknown parameters"):
        quantizer_from_spec({"_target_": "minklocpp.data.quantize.CylindricalQuantizer", "bogus": 1})
    with pytest.raises(ValueError, match="radial_m must be > 0"):
        CylindricalQuantizer(radial_m=0)


@pytest.mark.slow
def test_custom_run_with_cylindrical_cells_trains_evaluates_localises(tmp_path):
    raw = tmp_path / "raw"
    write_two_runs(raw)
    q = "{_target_:minklocpp.data.quantize.CylindricalQuantizer,scale_m:20,radial_m:0.5,angular_deg:2,height_m:0.25}"
    data = [
        "data=custom",
        f"data.root={raw}",
        f"data.prepared_dir={tmp_path / 'prep'}",
        "data/split=traversal",
        "data/submaps=accumulate",
        "data.benchmark.submaps.length_m=6",
        "data.benchmark.submaps.stride_m=3",
        "data.benchmark.pipeline.ground_removal=false",
        "data.benchmark.pipeline.min_range=0",
        "data.benchmark.pipeline.max_range=20",
        "data.benchmark.pipeline.scale_m=20",
        "data.benchmark.test_regions=[[0,75,15]]",
        "data.benchmark.val_regions=[[0,40,10]]",
        "data.benchmark.positive_radius=3",
        "data.benchmark.negative_radius=10",
        "data.benchmark.eval_radius=5",
        "data.loader.num_points=128",
        f"data.loader.quantizer={q}",
        "data.loader.val_batch_size=8",
        "data.loader.eval_batch_size=16",
        f"paths.log_dir={tmp_path / 'logs'}",
        f"paths.data_dir={tmp_path / 'd'}",
    ]
    run_opts = [
        "modality=cloud",
        "trainer.enable_progress_bar=false",
        "trainer.enable_model_summary=false",
        "threads=1",
    ]
    proc = run_script(
        "train.py",
        data
        + run_opts
        + ["trainer.max_epochs=1", "+trainer.limit_train_batches=1", f"hydra.run.dir={tmp_path / 'run'}"],
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    # eval.py without the quantizer on the command line: the checkpoint brings it back
    no_q = [o for o in data if not o.startswith("data.loader.quantizer")]
    proc = run_script(
        "eval.py", no_q + run_opts + [f"ckpt_path={tmp_path / 'run'}", f"hydra.run.dir={tmp_path / 'eval'}"]
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert json.loads((tmp_path / "eval" / "results.json").read_text())["cloud"]["ar1"] == pytest.approx(
        json.loads((tmp_path / "run" / "results.json").read_text())["cloud"]["ar1"]
    )
    proc = run_hydra_main(
        "index.py",
        no_q
        + [
            "threads=1",
            f"ckpt_path={tmp_path / 'run'}",
            f"out={tmp_path / 'index'}",  # in-process
            f"hydra.run.dir={tmp_path / 'ix'}",
        ],
    )  # (tests/conftest.py runs index.py's command line)
    assert proc.returncode == 0, proc.stderr[-4000:]
    meta = json.loads((tmp_path / "index" / "meta.json").read_text())
    assert meta["pipeline"]["quantizer"]["_target_"] == "minklocpp.data.quantize.CylindricalQuantizer"
    query = sorted((tmp_path / "prep" / "custom" / "run1" / "submaps").glob("*.bin"))[5]
    proc = run_main("localize.py", ["--index", str(tmp_path / "index"), "--cloud", str(query), "-k", "2", "--json"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(json.loads(proc.stdout)["matches"]) == 2
