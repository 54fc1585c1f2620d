"""data=custom end to end: synthetic scans placed along the real KITTI-00 trajectory (KITTI poses,
numbered .bin scans, images), validated, prepared, trained (one batch, for a checkpoint), evaluated with the
PointNetVLAD and the loop-closure protocols, indexed and localised; validate.py naming every problem of a
broken dataset; the two real HDL-32E scans read in every format and accumulated into one submap by their real
relative pose."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from scipy.spatial import cKDTree

import realdata
from customdata import matrix_to_quaternion, tree_digest, write_custom_kitti_run, write_two_runs
from minklocpp.data.benchmark.custom import CustomBenchmark
from minklocpp.data.custom.readers import CsvPoses, ScanReader, TumPoses, write_pcd
from minklocpp.data.custom.submaps import AccumulatedSubmaps, CloudPipeline, SingleScan
from minklocpp.data.formats import DataFormatError, read_ply_xyz, write_image
from tinyrun import run_hydra_main, run_main, run_script

VELO = "[[0,-1,0,0],[0,0,-1,0],[1,0,0,0],[0,0,0,1]]"


def overrides(raw, prep, tmp) -> list[str]:
    return [
        "data=custom",
        f"data.root={raw}",
        f"data.prepared_dir={prep}",
        "data/poses=kitti",
        "data/scan_times=frame_index",
        "data/images=frames",
        f"data.benchmark.sensor_to_pose={VELO}",
        "data.loader.num_points=256",
        "data.benchmark.eval_radius=10",
        "data.benchmark.split.database_time_s=170",
        "data.loader.val_batch_size=8",
        "data.loader.eval_batch_size=32",
        "data.loader.quantization_step=0.02",
        f"paths.log_dir={tmp / 'logs'}",
        f"paths.data_dir={tmp / 'data'}",
    ]


RUN = ["trainer.enable_progress_bar=false", "trainer.enable_model_summary=false", "threads=1"]


def _ok(proc):
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\nSTDOUT:\n{proc.stdout[-3000:]}\nSTDERR:\n{proc.stderr[-5000:]}"
    )
    return proc


@pytest.fixture(scope="module")
def kitti_custom(tmp_path_factory):
    poses, times = realdata.kitti00_files()
    tmp = tmp_path_factory.mktemp("custom")
    raw = tmp / "raw"
    write_custom_kitti_run(raw / "kitti00", poses, times, every=5)
    return tmp, raw


@pytest.mark.network
@pytest.mark.slow
def test_custom_kitti00_prepare_train_evaluate_localize(kitti_custom):
    tmp, raw = kitti_custom
    prep = tmp / "prepared"
    ov = overrides(raw, prep, tmp)
    before = tree_digest(raw)
    # validate.py, prepare.py and index.py in-process: their command lines run in tests/data/test_validate.py,
    # tests/data/test_prepare.py and tests/conftest.py; train.py and eval.py run here as commands
    v = _ok(run_hydra_main("validate.py", ov))
    assert "0 errors" in v.stdout and "909 scans" in v.stdout
    assert not prep.exists()  # validate writes nothing
    p = _ok(run_hydra_main("prepare.py", ov))
    summary = json.loads((prep / "minklocpp_prepared.json").read_text())["summary"]
    assert (
        summary["runs"] == {"kitti00": summary["submaps"]} and summary["submaps"] > 800
    )  # min_spacing 1 m drops standstills
    assert summary["training_tuples"] > 300 and summary["sets"]["test"]["queries"] > 20
    assert "prepared custom" in p.stdout
    assert tree_digest(raw) == before  # the sources are only read
    clouds = sorted((prep / "custom" / "kitti00" / "submaps").glob("*.bin"))
    assert len(clouds) == summary["submaps"] and all(c.stat().st_size == 256 * 24 for c in clouds[:50])
    assert (prep / "lidar2image_ndx.pickle").is_file() and len(
        list((prep / "images" / "kitti00").glob("*.png"))
    ) == summary["images"]
    again = _ok(run_hydra_main("prepare.py", ov))
    assert (
        json.loads(again.stdout[again.stdout.index("{") :])["seconds"] == summary["seconds"]
    )  # up to date: not rebuilt
    v = _ok(run_hydra_main("validate.py", ov))  # the prepared files, checked as training reads them
    assert "0 errors" in v.stdout and "evaluation sets" in v.stdout

    run = tmp / "run"  # one training batch, the validation and the test sets (debug=fast_dev_run: tests/training)
    _ok(
        run_script(
            "train.py", ov + RUN + ["trainer.max_epochs=1", "+trainer.limit_train_batches=1", f"hydra.run.dir={run}"]
        )
    )

    ev = tmp / "eval"
    out = _ok(
        run_script(
            "eval.py",
            ov
            + RUN
            + [
                f"ckpt_path={run}",
                "eval_set=trajectory",
                "eval.loop_closure.enabled=true",
                "eval.loop_closure.revisit_radius=5",
                "eval.sets=[test]",
                f"hydra.run.dir={ev}",
            ],
        )
    )
    res = json.loads((ev / "results.json").read_text())
    lc = res["loop_closure"]["trajectories"]["kitti00"]
    assert set(lc) == {"fused", "cloud", "image"}
    for r in lc.values():
        # the real trajectory revisits its start after ~300 s: hundreds of revisit queries at 5 m
        assert r["num_revisits"] > 100 and r["num_queries"] > 700 and 0 <= r["f1_max"] <= 1
        assert len(r["precision"]) == len(r["recall"]) == len(r["thresholds"]) > 100
    assert res["sets"]["test"]["fused"]["num_pairs"] == 1
    assert "loop closure (revisit <= 5.0 m" in out.stdout

    index = tmp / "index"
    _ok(
        run_hydra_main(
            "index.py", ov + ["threads=1", f"ckpt_path={run}", f"out={index}", f"hydra.run.dir={tmp / 'index_run'}"]
        )
    )
    query = clouds[len(clouds) // 2]
    loc = _ok(run_main("localize.py", ["--index", str(index), "--cloud", str(query), "-k", "3", "--json"]))
    assert len(json.loads(loc.stdout)["matches"]) == 3


def _frames(run, n, t0, rng, suffix=".pcd"):
    """A run of n scans 1 s apart along x (1.5 m/s), CSV poses, scans of random boxes, an image per scan."""
    run.mkdir(parents=True)
    (run / "poses.csv").write_text("timestamp,x,y,z,yaw\n" + "".join(f"{t0 + i},{1.5 * i},0,0,0\n" for i in range(n)))
    for i in range(n):
        pts = np.c_[rng.uniform(-20, 20, (300, 2)), rng.uniform(0.5, 3, 300), np.ones(300)]
        name = run / "scans" / f"{(t0 + i) * 1_000_000}{suffix}"
        name.parent.mkdir(exist_ok=True)
        write_pcd(name, pts.astype(np.float32)) if suffix == ".pcd" else np.save(name, pts)
        write_image(run / "images" / f"{(t0 + i) * 1_000_000 + 20_000}.png", np.zeros((8, 8, 3), np.uint8))


def test_validate_names_every_problem(tmp_path):
    rng = np.random.default_rng(0)
    raw = tmp_path / "raw"
    _frames(raw / "runA", 12, 100, rng)
    _frames(raw / "runB", 12, 500, rng, suffix=".npy")
    # runA: two poses out of time order
    lines = (raw / "runA" / "poses.csv").read_text().splitlines()
    lines[4], lines[5] = lines[5], lines[4]
    (raw / "runA" / "poses.csv").write_text("\n".join(lines) + "\n")
    # runB: an unreadable scan, a scan 30 s after the last pose, an image 0.5 s away from its scan
    (raw / "runB" / "scans" / "503000000.npy").write_bytes(b"not a numpy file")
    shutil.copy(raw / "runB" / "scans" / "504000000.npy", raw / "runB" / "scans" / "540000000.npy")
    (raw / "runB" / "images" / "507020000.png").rename(raw / "runB" / "images" / "507520000.png")
    ov = [
        "data=custom",
        f"data.root={raw}",
        f"data.prepared_dir={tmp_path / 'prep'}",
        "data/images=frames",
        "data.benchmark.test_regions=[]",
        "data.benchmark.train_runs=[]",
        "data.benchmark.images.max_dt_s=0.1",
        f"paths.data_dir={tmp_path}",
    ]
    before = tree_digest(raw)
    proc = run_hydra_main("validate.py", ov)  # in-process; the KITTI-00 test runs validate.py and prepare.py
    assert proc.returncode == 1, proc.stdout + proc.stderr
    out = proc.stdout
    assert "runA/poses.csv: poses out of time order: pose 4 (t = 103.0 s) is not after pose 3 (t = 104.0 s)" in out
    assert "runB/scans/503000000.npy: cannot read as a numeric .npy array" in out
    assert (
        "runB/scans/540000000.npy: scan without a pose: t = 540.000000 s lies outside the poses (500.000000 .. "
        "511.000000 s)" in out
    )
    assert "runB/images: 1 of 12 submaps have no image within 0.1 s" in out and "closest image 0.520 s away" in out
    assert tree_digest(raw) == before and not (tmp_path / "prep").exists()
    # prepare refuses the same data before writing anything
    proc = run_hydra_main("prepare.py", ov)
    assert proc.returncode != 0 and "poses out of time order" in proc.stderr and not (tmp_path / "prep").exists()


def test_a_bad_scan_stops_prepare_before_anything_is_written(tmp_path):
    raw = tmp_path / "raw"
    write_two_runs(raw, length=30.0)
    (raw / "run0" / "scans" / "110000000.pcd").write_bytes(b"VERSION 0.7\nFIELDS x y z\n")  # truncated header
    (raw / "run1" / "scans" / "scan_b.npy").write_bytes(b"")  # a name that is no timestamp
    b = CustomBenchmark(
        root=str(raw),
        prepared_dir=str(tmp_path / "prep"),
        poses=CsvPoses(),
        test_regions=[],
        train_runs=[],
        pipeline=CloudPipeline(num_points=64, ground_removal=False, min_range=0.0),
    )
    problems = []
    b.survey(lambda where, msg: problems.append((where, msg)))
    assert [(str(w).endswith("scan_b.npy"), "not a timestamp" in m) for w, m in problems] == [(True, True)]
    with pytest.raises(DataFormatError, match="scan_b.npy"):
        b.prepare(progress=False)
    (raw / "run1" / "scans" / "scan_b.npy").unlink()
    with pytest.raises(DataFormatError, match="110000000.pcd: PCD header has no DATA line"):
        b.prepare(progress=False)
    assert not (tmp_path / "prep").exists()


def test_prepared_dir_inside_the_sources_is_refused(tmp_path):
    with pytest.raises(ValueError, match=r"^prepared_dir \(.*\) lies inside root"):
        CustomBenchmark(root=str(tmp_path), prepared_dir=str(tmp_path / "prepared"), poses=CsvPoses())


def test_traversal_split_and_accumulated_submaps_on_two_runs(tmp_path):
    """Two runs of one straight route (CSV poses, .pcd and .npy scans): accumulated 6 m submaps,
    evaluation across traversals, no ground removal (a sensor without ground)."""
    raw = tmp_path / "raw"
    write_two_runs(raw)
    from minklocpp.data.custom.splits import TraversalSplit

    b = CustomBenchmark(
        root=str(raw),
        prepared_dir=str(tmp_path / "prep"),
        poses=CsvPoses(),
        submaps=AccumulatedSubmaps(6.0, 3.0),
        pipeline=CloudPipeline(num_points=128, min_range=0.0, max_range=None, ground_removal=False),
        split=TraversalSplit(),
        test_regions=[[0.0, 75.0, 15.0]],
        val_regions=[[0.0, 40.0, 10.0]],
        positive_radius=3.0,
        negative_radius=10.0,
        eval_radius=5.0,
    )
    summary = b.prepare(progress=False)
    assert summary["runs"] == {"run0": 28, "run1": 28}  # centres every 3 m from 3 m to 84 m of the 89 m travelled
    assert summary["sets"]["test"]["database"] == summary["sets"]["test"]["queries"] > 10
    from minklocpp.data.tuples import load_evaluation_sets

    db, q = load_evaluation_sets(*[getattr(b.files().eval_sets["test"], k) for k in ("database", "query")])
    assert len(db) == 2 and all(e[1 - n] for n in range(2) for e in q[n].values())  # matched across traversals
    assert b.is_prepared() and b.prepare(progress=False) == summary


@pytest.mark.network
def test_real_hdl32_scans_in_every_format_accumulate_by_their_pose(tmp_path):
    src_ply, tgt_ply, pose_txt = realdata.hdl32_files()
    T = np.loadtxt(pose_txt)  # target <- source
    src, tgt = read_ply_xyz(src_ply), read_ply_xyz(tgt_ply)
    reader = ScanReader()
    run = tmp_path / "raw" / "hdl32"
    (run / "scans").mkdir(parents=True)
    # the target scan at t = 0 s (identity pose), the source at t = 1 s (pose T), in four formats
    write_pcd(run / "scans" / "0.pcd", tgt, binary=True)
    shutil.copy(src_ply, run / "scans" / "1000000.ply")
    np.save(tmp_path / "src.npy", src)
    src.astype("<f4").tofile(tmp_path / "src.bin")
    write_pcd(tmp_path / "src_ascii.pcd", src, binary=False)
    for other in ("src.npy", "src.bin", "src_ascii.pcd"):
        np.testing.assert_allclose(
            reader(tmp_path / other), reader(run / "scans" / "1000000.ply"), rtol=1e-5, atol=1e-4
        )
    q = matrix_to_quaternion(T[:3, :3])
    (run / "poses.txt").write_text(
        f"0.0 0 0 0 0 0 0 1\n1.0 {T[0, 3]} {T[1, 3]} {T[2, 3]} {q[0]} {q[1]} {q[2]} {q[3]}\n"
    )
    metric = CloudPipeline(
        num_points=None, min_range=0.0, max_range=None, ground_removal=False, scale_m=100.0, negate=False
    )
    bench = CustomBenchmark(
        root=str(run),
        prepared_dir=str(tmp_path / "prep"),
        poses=TumPoses(),
        submaps=AccumulatedSubmaps(10.0, 1.0),
        pipeline=metric,
        max_pose_gap_s=2.0,
    )
    (survey,) = bench.survey()
    plan = bench.submaps.plan(survey.planar)[0]
    assert sorted(plan.members.tolist()) == [0, 1] and plan.anchor in (0, 1)
    together = bench.make_submap(survey, plan, 0) * 100.0  # metres in the anchor's frame, scans in member order
    scans = [reader(f)[:, :3].astype(np.float64) for f in survey.files]
    n0 = scans[0].shape[0]
    assert together.shape[0] == n0 + scans[1].shape[0]  # nothing cropped, nothing resampled
    other = 1 - plan.anchor
    moved = together[n0:] if other == 1 else together[:n0]

    # beyond the near field (ego returns fixed in the sensor frame), the other scan's points fall on the
    # anchor's surfaces once moved by the real pose: the 75th-percentile distance to them is far smaller
    # than unmoved, and than moved the wrong way (the pose inverted)
    def p75(points):
        far = lambda x: x[np.linalg.norm(x, axis=1) > 3.0]  # noqa: E731
        return float(np.percentile(cKDTree(far(scans[plan.anchor])).query(far(points))[0], 75))

    rel = np.linalg.inv(survey.poses[plan.anchor]) @ survey.poses[other]
    inverse = scans[other] @ np.linalg.inv(rel)[:3, :3].T + np.linalg.inv(rel)[:3, 3]
    aligned, raw, wrong = p75(moved), p75(scans[other]), p75(inverse)
    assert aligned < 0.2 and aligned < 0.6 * raw and aligned < 0.5 * wrong, (aligned, raw, wrong)
    # the standard pipeline turns each real scan into a valid 4096-point submap
    single = CustomBenchmark(
        root=str(run),
        prepared_dir=str(tmp_path / "prep"),
        poses=TumPoses(),
        submaps=SingleScan(),
        pipeline=CloudPipeline(num_points=4096),
        max_pose_gap_s=2.0,
    )
    (s,) = single.survey()
    for p in single.submaps.plan(s.planar):
        cloud = single.make_submap(s, p, 0)
        assert cloud.shape == (4096, 3) and np.abs(cloud).max() <= 1.0
