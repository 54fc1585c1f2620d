"""Case 5 of issue 25: prepared data is fingerprinted by the content of its sources.

Before: the ``data=custom`` manifest recorded scan names and sizes only, so a scan rotated by 90 degrees at
the same size gave "prepared in 0.0 s", the old submap, and 0 errors from validate.py; KITTI's manifest
recorded the config alone. After: a SHA-256 per scan, pose file and image; prepare.py re-prepares a changed
source (naming it), validate.py reports it as an error, and an old manifest is prepared again with a message.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import hydra
import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from customdata import tree_digest, write_two_runs
from minklocpp.data.benchmark.kitti import KittiBenchmark
from minklocpp.data.benchmark.base import CUSTOM_MANIFEST_FORMAT, MANIFEST
from minklocpp.data.formats import read_cloud_bin, write_image, write_kitti_bin
from minklocpp.data.sources import changed_sources, file_record, record_sources
from minklocpp.data.validate import validate_benchmark
from tinydata import CONF
from tinyrun import run_hydra_main, run_script


def _overrides(raw: Path, prep: Path) -> list[str]:
    return [
        "data=custom",
        f"data.root={raw}",
        f"data.prepared_dir={prep}",
        "data.benchmark.test_regions=[]",
        "data.benchmark.train_runs=[]",
        "data.loader.num_points=64",
        "data.benchmark.pipeline.ground_removal=false",
        "data.benchmark.pipeline.min_range=0.0",
        f"paths.data_dir={prep.parent}",
    ]


def _benchmark(raw: Path, prep: Path):  # noqa: ANN202 - a CustomBenchmark, built from the config validate.py reads
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("prepare", overrides=_overrides(raw, prep))
    return hydra.utils.instantiate(cfg.data.benchmark)


def _rotate_90(path: Path) -> None:
    """Rewrite a .npy scan rotated by 90 degrees about z: the same size, other content."""
    pts = np.load(path)
    rot = pts.copy()
    rot[:, 0], rot[:, 1] = -pts[:, 1], pts[:, 0]
    np.save(path, rot)


@pytest.fixture
def prepared(tmp_path: Path) -> tuple[Path, Path, object]:
    raw, prep = tmp_path / "raw", tmp_path / "prep"
    write_two_runs(raw, length=30.0)
    bench = _benchmark(raw, prep)
    bench.prepare(progress=False)
    return raw, prep, bench


def _submap_of(prep: Path, scan: Path) -> Path:
    """The prepared submap of one scan (single-scan submaps are named by the scan's time in microseconds)."""
    return prep / "custom" / scan.parent.parent.name / "submaps" / f"{int(scan.stem)}.bin"


def test_file_record_and_changes_are_content_hashes(tmp_path: Path) -> None:
    """Oracle: hashlib over the bytes; a same-size edit is found by the full check and, with a new
    modification time, by the quick one; a new and a removed file are changes."""
    import hashlib

    a, b = tmp_path / "a.bin", tmp_path / "b.bin"
    a.write_bytes(b"\x01" * 3000)
    b.write_bytes(b"xyz")
    rec = record_sources({"a.bin": a, "b.bin": b})
    assert rec["a.bin"]["sha256"] == hashlib.sha256(b"\x01" * 3000).hexdigest() and rec["a.bin"]["size"] == 3000
    assert changed_sources(rec, {"a.bin": a, "b.bin": b}, full=True) == []
    st = a.stat()
    a.write_bytes(b"\x02" + b"\x01" * 2999)  # same size, one byte differs
    assert changed_sources(rec, {"a.bin": a, "b.bin": b}, full=False) == [
        (str(a), "changed since the last prepare (same size, different content: SHA-256 differs)")
    ]
    os.utime(a, ns=(st.st_atime_ns, st.st_mtime_ns))  # the old modification time put back: only the full check sees it
    assert changed_sources(rec, {"a.bin": a, "b.bin": b}, full=False) == []
    assert [w for w, _ in changed_sources(rec, {"a.bin": a, "b.bin": b}, full=True)] == [str(a)]
    c = tmp_path / "c.bin"
    c.write_bytes(b"")
    assert changed_sources(rec, {"a.bin": a, "c.bin": c}, full=False)[:2] == [
        (str(c), "new since the last prepare"),
        ("b.bin", "removed since the last prepare"),
    ]
    a.write_bytes(b"\x01" * 3001)
    assert changed_sources({"a.bin": file_record(b)}, {"a.bin": a}, full=False) == [
        (str(a), "changed since the last prepare (3 -> 3001 bytes)")
    ]


def test_a_rotated_scan_at_the_same_size_is_detected_and_re_prepared(prepared) -> None:
    """The probe's case: validate.py (exit 1) names the rotated scan; prepare.py (exit 0) names it and rebuilds
    its submap, which then equals the submap of a fresh prepare of the changed data; every other submap and
    every source file stays as it was."""
    raw, prep, bench = prepared
    scan = sorted((raw / "run1" / "scans").iterdir())[3]
    size = scan.stat().st_size
    old_submap = _submap_of(prep, scan).read_bytes()
    others = {p: p.read_bytes() for p in (prep / "custom").rglob("*.bin") if p != _submap_of(prep, scan)}
    _rotate_90(scan)
    assert scan.stat().st_size == size
    sources = tree_digest(raw)
    assert not bench.is_prepared()  # the data module's quick check (a new modification time) already sees it

    proc = run_hydra_main("validate.py", _overrides(raw, prep))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert (
        f"{scan}: changed since the last prepare (same size, different content: SHA-256 differs); the prepared files "
        "in "
        f"{prep} were made from the old one: run prepare.py again"
    ) in proc.stdout
    assert "1 error" in proc.stdout

    proc = run_script("prepare.py", _overrides(raw, prep))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert f"{scan}: changed since the last prepare" in proc.stdout  # the summary's reprepared_because
    assert "preparing again" in proc.stderr + proc.stdout
    new_submap = _submap_of(prep, scan).read_bytes()
    assert new_submap != old_submap
    fresh = prep.parent / "fresh"
    _benchmark(raw, fresh).prepare(progress=False)  # the oracle: the changed data prepared from scratch
    assert new_submap == _submap_of(fresh, scan).read_bytes()
    assert all(p.read_bytes() == data for p, data in others.items())
    assert tree_digest(raw) == sources  # the sources are only read

    report = validate_benchmark(_benchmark(raw, prep), num_points=64, progress=False)
    assert report.errors == []
    assert _benchmark(raw, prep).is_prepared(full=True)


def test_a_same_size_edit_with_the_old_time_is_found_by_prepare(prepared) -> None:
    """An edit that keeps size and modification time passes the quick check of the data module but not
    prepare.py's full hash: the submap is rebuilt from the rotated scan."""
    raw, prep, bench = prepared
    scan = sorted((raw / "run0" / "scans").iterdir())[0]
    pcd_text = scan.read_bytes()
    st = scan.stat()
    data = bytearray(pcd_text)
    data[-5] ^= 0x01  # one bit of the last point's data
    scan.write_bytes(bytes(data))
    os.utime(scan, ns=(st.st_atime_ns, st.st_mtime_ns))
    assert bench.is_prepared() and not bench.is_prepared(full=True)
    summary = bench.prepare(progress=False)
    assert summary["reprepared_because"] == [
        f"{scan}: changed since the last prepare (same size, different content: SHA-256 differs)"
    ]
    assert bench.is_prepared(full=True)


@pytest.mark.parametrize("change", ["pose", "image", "new_scan", "removed_scan"])
def test_pose_files_images_and_the_listing_are_fingerprinted(tmp_path: Path, change: str) -> None:
    raw, prep = tmp_path / "raw", tmp_path / "prep"
    write_two_runs(raw, length=30.0)
    for run in ("run0", "run1"):  # an image per scan, 20 ms after it
        for scan in sorted((raw / run / "scans").iterdir()):
            write_image(raw / run / "images" / f"{int(scan.stem) + 20_000}.png", np.zeros((8, 8, 3), np.uint8))
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("prepare", overrides=_overrides(raw, prep) + ["data/images=frames"])
    bench = hydra.utils.instantiate(cfg.data.benchmark)
    bench.prepare(progress=False)
    assert bench.is_prepared(full=True)
    scans = sorted((raw / "run1" / "scans").iterdir())
    if change == "pose":  # one digit of one pose, same size
        text = (raw / "run1" / "poses.csv").read_text()
        path = raw / "run1" / "poses.csv"
        path.write_text(text.replace("\n902,2.3,0\n", "\n902,2.4,0\n"))
        assert path.read_text() != text and len(path.read_text()) == len(text)
        expect = [(str(path), "changed since the last prepare (same size, different content: SHA-256 differs)")]
    elif change == "image":
        path = sorted((raw / "run1" / "images").iterdir())[2]
        write_image(path, np.full((8, 8, 3), 255, np.uint8))
        expect = [(str(path), "changed since the last prepare (same size, different content: SHA-256 differs)")]
        if path.stat().st_size != bench._manifest()["sources"][f"run1/images/{path.name}"]["size"]:
            expect = [
                (
                    str(path),
                    "changed since the last prepare "
                    f"({bench._manifest()['sources'][f'run1/images/{path.name}']['size']} -> "
                    f"{path.stat().st_size} bytes)",
                )
            ]
    elif change == "new_scan":
        path = scans[0].with_name(f"{int(scans[3].stem) + 500_000}.npy")  # between two poses, with its own image
        shutil.copy(scans[3], path)
        image = raw / "run1" / "images" / f"{int(path.stem) + 20_000}.png"
        write_image(image, np.zeros((8, 8, 3), np.uint8))
        expect = [(str(image), "new since the last prepare"), (str(path), "new since the last prepare")]
    else:
        path = scans[5]
        path.unlink()
        expect = [(f"run1/scans/{path.name}", "removed since the last prepare")]
    assert bench.prepared_state(full=False) == ("sources", expect)
    report = validate_benchmark(bench, num_points=64, progress=False)
    assert [(str(p.where), p.message.split(";")[0]) for p in report.problems if p.severity == "error"] == expect
    summary = bench.prepare(progress=False)
    assert summary["reprepared_because"] == [f"{w}: {m}" for w, m in expect] and bench.is_prepared(full=True)


def test_an_old_manifest_is_prepared_again_with_a_message(prepared) -> None:
    """A manifest of the previous format (names and sizes only) is not trusted: validate.py says it will be
    prepared again (no error: nothing is known to be stale), prepare.py does so and says why."""
    raw, prep, bench = prepared
    m = json.loads((prep / MANIFEST).read_text())
    m["format"] = "custom-2"
    m["sources"] = {"run0": {"listing": "0" * 64, "poses": {}}}
    (prep / MANIFEST).write_text(json.dumps(m))
    assert bench.prepared_state() == ("old", []) and not bench.is_prepared()
    report = validate_benchmark(bench, num_points=64, progress=False)
    assert [(str(p.where), p.message) for p in report.problems if "earlier version" in p.message] == [
        (
            str(prep / MANIFEST),
            "written by an earlier version (format custom-2, without content hashes of the sources): "
            "prepare.py prepares the data again",
        )
    ]
    summary = bench.prepare(progress=False)
    assert summary["reprepared_because"] == [
        f"{prep / MANIFEST}: written by an earlier version (format custom-2, no content hashes "
        f"of the sources; this version writes {CUSTOM_MANIFEST_FORMAT})"
    ]
    assert json.loads((prep / MANIFEST).read_text())["format"] == CUSTOM_MANIFEST_FORMAT and bench.is_prepared(
        full=True
    )


def test_kitti_records_its_sources_and_re_prepares_a_changed_scan(tmp_path: Path) -> None:
    """KITTI's manifest recorded the config only; now a changed Velodyne scan (same size) is named by
    validate and re-prepared, its cloud rebuilt from the new scan; a manifest without sources is re-prepared."""
    from minklocpp.data.kitti import preprocess_kitti_scan
    from minklocpp.data.preprocess import SubmapPreprocessor

    root = tmp_path / "kitti"
    (root / "poses").mkdir(parents=True)
    (root / "poses" / "00.txt").write_text("".join(f"1 0 0 0.0 0 1 0 0 0 0 1 {z!r}\n" for z in (0.0, 3.0, 4.0)))
    seq = root / "sequences" / "00"
    seq.mkdir(parents=True)
    (seq / "times.txt").write_text("0.0\n1.0\n2.0\n")
    rng = np.random.default_rng(3)
    for f in range(3):
        r, a = rng.uniform(3, 40, 6000), rng.uniform(-np.pi, np.pi, 6000)
        scan = np.c_[r * np.cos(a), r * np.sin(a), rng.uniform(-1.7, 3, 6000), rng.uniform(0, 1, 6000)].astype(
            np.float32
        )
        write_kitti_bin(seq / "velodyne" / f"{f:06d}.bin", scan)
        write_image(seq / "image_2" / f"{f:06d}.png", np.full((6, 8, 3), 40 * f, dtype=np.uint8))
    bench = KittiBenchmark(
        root=str(root),
        prepared_dir=str(tmp_path / "prep"),
        sequence="00",
        database_time=1.0,
        positive_radius=5.0,
        min_displacement=0.0,
        num_points=4096,
        min_range=0.0,
        max_range=80.0,
        num_workers=1,
        ground_removal=False,
    )
    bench.prepare(progress=False)
    assert bench.is_prepared(full=True)
    assert set(json.loads((tmp_path / "prep" / "minklocpp_prepared.json").read_text())["sources"]) == {
        "poses/00.txt",
        "sequences/00/times.txt",
        *(f"sequences/00/velodyne/{f:06d}.bin" for f in range(3)),
    }
    path = seq / "velodyne" / "000001.bin"
    scan = np.fromfile(path, dtype="<f4").reshape(-1, 4)
    rot = scan.copy()
    rot[:, 0], rot[:, 1] = -scan[:, 1], scan[:, 0]
    write_kitti_bin(path, rot)
    assert not bench.is_prepared()
    report = validate_benchmark(bench, num_points=4096, progress=False)
    assert [(str(p.where), p.message.split(";")[0]) for p in report.problems if p.severity == "error"] == [
        (str(path), "changed since the last prepare (same size, different content: SHA-256 differs)")
    ]
    summary = bench.prepare(progress=False)
    assert summary["reprepared_because"] == [
        f"{path}: changed since the last prepare (same size, different content: SHA-256 differs)"
    ]
    cloud = read_cloud_bin(tmp_path / "prep" / "kitti" / "00" / "pointcloud_4096" / "000001.bin")
    pre = SubmapPreprocessor(num_points=4096, max_range=80.0, min_range=0.0, ground_removal=False)
    np.testing.assert_array_equal(cloud, preprocess_kitti_scan(rot, pre, "00", 1))
    m = json.loads((tmp_path / "prep" / "minklocpp_prepared.json").read_text())
    del m["sources"]  # a manifest of the previous version
    (tmp_path / "prep" / "minklocpp_prepared.json").write_text(json.dumps(m))
    assert bench.prepared_state() == ("old", [])
    assert "earlier version" in bench.prepare(progress=False)["reprepared_because"][0] and bench.is_prepared(full=True)
