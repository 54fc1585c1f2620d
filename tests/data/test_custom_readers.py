"""The readers of data=custom against files written here by hand (PCD headers of every DATA kind,
PLY ascii / binary, .npy, .bin) and the pose formats (CSV, TUM, KITTI), with their errors."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from minklocpp.data.custom.readers import (
    CsvPoses,
    KittiPoses,
    ScanReader,
    StemFrameIndex,
    StemTimestamps,
    TumPoses,
    _lzf_decompress,
    interpolate_poses,
    read_pcd,
    write_pcd,
)
from minklocpp.data.formats import DataFormatError

PTS = np.array([[1.5, -2.0, 0.25, 7.0], [3.0, 4.0, -1.0, 200.0], [0.0, 0.5, 9.5, 0.0]], dtype=np.float32)


def _pcd_header(kind: str, fields="x y z intensity", size="4 4 4 4", typ="F F F F", count="1 1 1 1", n=3) -> bytes:
    return (
        f"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {typ}\nCOUNT "
        f"{count}\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n"
    ).encode()


def test_pcd_ascii_hand_written(tmp_path):
    body = "".join(f"{x} {y} {z} {i}\n" for x, y, z, i in PTS.tolist())
    (tmp_path / "a.pcd").write_bytes(_pcd_header("ascii") + body.encode())
    np.testing.assert_array_equal(read_pcd(tmp_path / "a.pcd"), PTS)


def test_pcd_binary_with_padding_double_and_rgb_fields(tmp_path):
    # PCL writes x y z _ (padding) rgb; here x y z as float64, a padding float, rgb as uint32, no intensity
    rec = b"".join(struct.pack("<dddfI", *p[:3], 0.0, 0xFF00FF) for p in PTS.tolist())
    head = _pcd_header("binary", "x y z _ rgb", "8 8 8 4 4", "F F F F U", "1 1 1 1 1")
    (tmp_path / "b.pcd").write_bytes(head + rec)
    out = read_pcd(tmp_path / "b.pcd")
    np.testing.assert_array_equal(out[:, :3], PTS[:, :3])
    assert (out[:, 3] == 0).all()  # no intensity field


def _lzf_literals(data: bytes) -> bytes:
    """LZF of literal runs only (<= 32 bytes each): valid input for any LZF decoder."""
    return b"".join(bytes([len(data[i : i + 32]) - 1]) + data[i : i + 32] for i in range(0, len(data), 32))


def test_pcd_binary_compressed_lzf(tmp_path):
    cols = b"".join(PTS[:, j].astype("<f4").tobytes() for j in range(4))  # column-major, as PCL stores it
    comp = _lzf_literals(cols)
    (tmp_path / "c.pcd").write_bytes(_pcd_header("binary_compressed") + struct.pack("<II", len(comp), len(cols)) + comp)
    np.testing.assert_array_equal(read_pcd(tmp_path / "c.pcd"), PTS)
    # a header whose uncompressed size disagrees with the data
    (tmp_path / "bad.pcd").write_bytes(
        _pcd_header("binary_compressed") + struct.pack("<II", len(comp), len(cols) + 4) + comp
    )
    with pytest.raises(DataFormatError, match="bad.pcd.*decompressed to 48 bytes, the header says 52"):
        read_pcd(tmp_path / "bad.pcd")


def test_lzf_overlapping_back_reference():
    # "abc" literal, then a back reference of length 6 at distance 3: the copy overlaps what it writes
    assert _lzf_decompress(bytes([2]) + b"abc" + bytes([(4 << 5) | 0, 2]), 9) == b"abcabcabc"


def test_pcd_errors_name_the_file(tmp_path):
    (tmp_path / "noxyz.pcd").write_bytes(_pcd_header("ascii", "a b c", "4 4 4", "F F F", "1 1 1", 1) + b"1 2 3\n")
    with pytest.raises(DataFormatError, match="noxyz.pcd.*no x, y, z"):
        read_pcd(tmp_path / "noxyz.pcd")
    (tmp_path / "short.pcd").write_bytes(_pcd_header("binary") + PTS.tobytes()[:20])
    with pytest.raises(DataFormatError, match="short.pcd.*binary body"):
        read_pcd(tmp_path / "short.pcd")
    (tmp_path / "nodata.pcd").write_bytes(b"VERSION 0.7\nFIELDS x y z\n")
    with pytest.raises(DataFormatError, match="nodata.pcd.*no DATA"):
        read_pcd(tmp_path / "nodata.pcd")


def test_write_pcd_round_trips_both_kinds(tmp_path):
    for binary in (True, False):
        write_pcd(tmp_path / f"w{binary}.pcd", PTS, binary=binary)
        np.testing.assert_allclose(read_pcd(tmp_path / f"w{binary}.pcd"), PTS, rtol=1e-6)


def test_ply_ascii_and_binary_through_the_scan_reader(tmp_path):
    head = (
        "ply\nformat {fmt} 1.0\ncomment hand-written\nelement vertex 3\n"
        "property float x\nproperty float y\nproperty float z\nproperty float intensity\nend_header\n"
    )
    (tmp_path / "a.ply").write_text(
        head.format(fmt="ascii") + "".join(" ".join(map(str, p)) + "\n" for p in PTS.tolist())
    )
    (tmp_path / "b.ply").write_bytes(head.format(fmt="binary_little_endian").encode() + PTS.astype("<f4").tobytes())
    reader = ScanReader()
    for name in ("a.ply", "b.ply"):
        np.testing.assert_array_equal(reader(tmp_path / name), PTS)


def test_bin_and_npy(tmp_path):
    PTS.astype("<f4").tofile(tmp_path / "k.bin")
    np.testing.assert_array_equal(ScanReader()(tmp_path / "k.bin"), PTS)
    PTS[:, :3].astype("<f8").tofile(tmp_path / "d.bin")
    np.testing.assert_array_equal(ScanReader(bin_columns=3, bin_dtype="float64")(tmp_path / "d.bin")[:, :3], PTS[:, :3])
    with pytest.raises(DataFormatError, match="k.bin: 12 float32 values is not a non-empty multiple of 5"):
        ScanReader(bin_columns=5)(tmp_path / "k.bin")
    np.save(tmp_path / "p.npy", PTS[:, :3].astype(np.float64))
    out = ScanReader()(tmp_path / "p.npy")
    np.testing.assert_array_equal(out[:, :3], PTS[:, :3])
    assert (out[:, 3] == 0).all()
    np.save(tmp_path / "o.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(DataFormatError, match="o.npy"):
        ScanReader()(tmp_path / "o.npy")  # an object array needs pickle: refused


def test_scan_reader_lists_only_its_suffixes(tmp_path):
    for name in ("2.bin", "1.pcd", "notes.txt", ".hidden.bin"):
        (tmp_path / name).write_bytes(b"")
    assert [p.name for p in ScanReader(suffixes=[".bin", "pcd"]).list(tmp_path)] == ["1.pcd", "2.bin"]
    with pytest.raises(ValueError, match="suffixes"):
        ScanReader(suffixes=[".las"])


def test_csv_poses_with_and_without_yaw(tmp_path):
    (tmp_path / "poses.csv").write_text("timestamp,x,y,yaw\n0.0,1,2,0\n1.0,3,2,90\n")
    tr = CsvPoses(yaw_degrees=True)(tmp_path)
    np.testing.assert_array_equal(tr.times, [0.0, 1.0])
    np.testing.assert_allclose(tr.planar, [[2, 1], [2, 3]])  # [northing = y, easting = x]
    np.testing.assert_allclose(tr.poses[1, :3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # yaw 90 deg: x -> y
    (tmp_path / "bad.csv").write_text("t,x,y\n0,1,2\n")
    with pytest.raises(DataFormatError, match="bad.csv.*lacks.*timestamp"):
        CsvPoses(file="bad.csv")(tmp_path)
    (tmp_path / "nan.csv").write_text("timestamp,x,y\n0,1,2\n1,nan,2\n")
    with pytest.raises(DataFormatError, match="nan.csv:3: non-finite"):
        CsvPoses(file="nan.csv")(tmp_path)


def test_tum_poses_quaternion(tmp_path):
    s = np.sqrt(0.5)
    (tmp_path / "poses.txt").write_text(f"# comment\n1.0 1 2 3 0 0 0 1\n2.0 4 5 6 0 0 {s} {s}\n")
    tr = TumPoses()(tmp_path)
    np.testing.assert_allclose(tr.poses[1, :3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # 90 deg about z
    np.testing.assert_allclose(tr.planar, [[2, 1], [5, 4]])
    (tmp_path / "z.txt").write_text("1.0 1 2 3 0 0 0 0\n")
    with pytest.raises(DataFormatError, match="z.txt:1: zero quaternion"):
        TumPoses(file="z.txt")(tmp_path)


def test_kitti_poses_times_and_frame_index(tmp_path):
    rows = [np.c_[np.eye(3), [x, 0, 2 * x]].reshape(-1) for x in range(3)]
    (tmp_path / "poses.txt").write_text("".join(" ".join(map(str, r)) + "\n" for r in rows))
    (tmp_path / "times.txt").write_text("0.0\n0.1\n0.2\n")
    tr = KittiPoses()(tmp_path)
    np.testing.assert_allclose(tr.planar, [[0, 0], [2, 1], [4, 2]])  # [z, x]
    files = [tmp_path / "000001.bin", tmp_path / "000005.bin"]
    t = StemFrameIndex()(files, tr)
    assert t[0] == pytest.approx(0.1) and np.isnan(t[1])
    (tmp_path / "times2.txt").write_text("0.0\n0.1\n")
    with pytest.raises(DataFormatError, match="times2.txt: 2 times for the 3 poses"):
        KittiPoses(times_file="times2.txt")(tmp_path)


def test_stem_timestamps_and_interpolation(tmp_path):
    (tmp_path / "poses.csv").write_text("timestamp,x,y\n0,0,0\n1,10,0\n5,10,0\n")
    tr = CsvPoses()(tmp_path)
    files = [tmp_path / f"{n}.pcd" for n in ("500000", "1000000", "3000000", "9000000")]
    t = StemTimestamps(unit_s=1e-6)(files, tr)
    np.testing.assert_allclose(t, [0.5, 1.0, 3.0, 9.0])
    _, planar, ok = interpolate_poses(tr, t, max_gap_s=2.0)
    np.testing.assert_allclose(planar[:2], [[0, 5], [0, 10]])
    assert ok.tolist() == [True, True, False, False]  # 3.0 s lies in a 4 s gap; 9.0 s after the last pose
    with pytest.raises(DataFormatError, match="scan_x.*not a timestamp"):
        StemTimestamps()([tmp_path / "scan_x.bin"], tr)
    assert StemTimestamps(unit_s=1.0, prefix="scan_")([tmp_path / "scan_2.5.bin"], tr)[0] == 2.5


def test_poses_out_of_order_are_listed(tmp_path):
    (tmp_path / "poses.csv").write_text("timestamp,x,y\n0,0,0\n2,1,0\n1,2,0\n1,3,0\n")
    msgs = CsvPoses()(tmp_path).order_problems()
    assert len(msgs) == 2 and msgs[0].startswith("pose 2 (t = 1.0 s) is not after pose 1")
