"""Every bad input ends the command with exit status 1 and one clear last line naming the file (or the config
key) and the problem, with no traceback as the last line, and leaves the files it read as they were.

Before, each case ended differently: a pose at 1e300 m in a scipy ``ValueError`` traceback ("floating
point overflow", no file); an ASCII PCD header claiming 10^12 points in a ``MemoryError`` (21.8 TiB); an
export manifest missing a key in a ``KeyError`` traceback; a garbage ``.onnx`` in ONNX Runtime's protobuf
error; a damaged ``.faiss`` in FAISS's C++ trace; a full disk during a checkpoint save behind Hydra's
"Set the environment variable HYDRA_FULL_ERROR=1" line; ``+module.lr_overrides.<typo>`` trained silently
without the override.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from customdata import tree_digest, write_two_runs
from run_helpers import run
from tinyrun import run_hydra_main, run_main, tiny_overrides


def last_line(proc: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in (proc.stdout + "\n" + proc.stderr).splitlines() if ln.strip()]
    # stderr comes last: the command's final word
    err = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    return err[-1] if err else lines[-1]


def refused(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """The last line of a command that must have exited 1, checked to hold every needle and no traceback."""
    line = last_line(proc)
    assert proc.returncode == 1, f"exit {proc.returncode}\n{proc.stderr[-3000:]}"
    assert all(n in line for n in needles), f"last line {line!r} lacks {needles}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert not line.startswith(("  File", "Set the environment")), line
    return line


# ---------------------------------------------------------------------------------------------- custom data


def custom_overrides(raw: Path, tmp: Path) -> list[str]:
    return [
        "data=custom",
        f"data.root={raw}",
        f"data.prepared_dir={tmp / 'prep'}",
        "data.loader.num_points=64",
        "data.benchmark.pipeline.ground_removal=false",
        "data.benchmark.pipeline.min_range=0",
        "data.benchmark.test_regions=[]",
        "data.benchmark.train_runs=[]",
        f"paths.log_dir={tmp / 'logs'}",
        f"paths.data_dir={tmp / 'data'}",
    ]


@pytest.fixture
def raw(tmp_path: Path) -> Path:
    raw = tmp_path / "raw"
    write_two_runs(raw, length=20.0)
    return raw


def test_a_pose_at_1e300_m_names_the_pose_file_and_line(raw, tmp_path):
    poses = raw / "run0" / "poses.csv"
    lines = poses.read_text().splitlines()
    t = lines[5].split(",")[0]
    lines[5] = f"{t},1e300,0"  # line 6 of the file (the header is line 1)
    poses.write_text("\n".join(lines) + "\n")
    before = tree_digest(raw)
    line = refused(
        run_hydra_main("prepare.py", custom_overrides(raw, tmp_path)), f"{poses}:6: position 1e+300 m is beyond"
    )
    assert line.startswith("prepare.py: error: ")
    assert tree_digest(raw) == before and not (tmp_path / "prep").exists()


def test_an_ascii_pcd_header_claiming_10_12_points_names_the_scan(raw, tmp_path):
    from minklocpp.data.custom.readers import read_pcd

    scan = sorted((raw / "run0" / "scans").glob("*.pcd"))[3]
    scan.write_bytes(
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1000000000000\nHEIGHT 1\n"
        b"POINTS 1000000000000\nDATA ascii\n1 2 3\n4 5 6\n"
    )
    with pytest.raises(ValueError, match=r"header says 1000000000000 points .* the ascii body has only 2 lines"):
        read_pcd(scan)  # refused before any allocation (was: MemoryError, 21.8 TiB)
    before = tree_digest(raw)
    refused(run_hydra_main("prepare.py", custom_overrides(raw, tmp_path)), str(scan), "1000000000000 points")
    assert tree_digest(raw) == before and not (tmp_path / "prep").exists()


# ---------------------------------------------------------------------------------------------- index and export


@pytest.fixture
def index_dir(tmp_path: Path) -> Path:
    """A small place index (random descriptors) as src/index.py writes it."""
    from minklocpp.localization.index import PlaceIndex

    rng = np.random.default_rng(0)
    vecs = {"fused": rng.normal(size=(40, 8)).astype(np.float32)}
    pos = np.c_[np.arange(40) * 5.0, np.zeros(40)]
    idx = PlaceIndex.build(
        vecs,
        pos,
        ["run0"] * 40,
        [f"run0/{i}.bin" for i in range(40)],
        meta={
            "checkpoint": str(tmp_path / "run" / "checkpoints" / "last.ckpt"),
            "pipeline": {"quantization_step": 0.01, "max_points": None, "image_size": None},
        },
    )
    return idx.save(tmp_path / "index")


def _tree(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _localize(index_dir: Path, *args: str) -> subprocess.CompletedProcess:
    query = index_dir.parent / "query.npy"
    np.save(query, np.random.default_rng(1).uniform(-1, 1, (256, 3)))
    return run_main(
        "localize.py", ["--index", str(index_dir), "--cloud", str(query), *args]
    )  # in-process: exit code and message


def test_a_damaged_faiss_file_names_the_file(index_dir):
    faiss_file = index_dir / "fused.faiss"
    faiss_file.write_bytes(faiss_file.read_bytes()[:100])
    before = _tree(index_dir)
    refused(_localize(index_dir), f"{faiss_file}: not a readable FAISS index")
    assert _tree(index_dir) == before


def _export(folder: Path, graph: bytes, drop: str | None = None) -> Path:
    from minklocpp.localization.exported import MANIFEST, MANIFEST_VERSION

    folder.mkdir(parents=True)
    (folder / "cloud.onnx").write_bytes(graph)
    manifest = {
        "manifest_version": MANIFEST_VERSION,
        "format": "onnx",
        "model_fingerprint": "0" * 64,
        "descriptor_dims": {"cloud": 8},
        "input_pipeline": {"points": {"quantization_step": 0.01}},
        "graphs": {"cloud": {"file": "cloud.onnx", "sha256": hashlib.sha256(graph).hexdigest()}},
    }
    manifest.pop(drop, None)
    (folder / MANIFEST).write_text(json.dumps(manifest))
    return folder


@pytest.mark.parametrize("key", ["graphs", "descriptor_dims"])
def test_an_export_manifest_missing_a_key_names_the_manifest_and_the_key(index_dir, tmp_path, key):
    export = _export(tmp_path / "export", b"any", drop=key)
    before = _tree(export)
    proc = _localize(index_dir, "--runtime", "onnx", "--export", str(export))
    refused(proc, f"{export / 'manifest.json'}: no '{key}'")
    assert _tree(export) == before


def test_a_garbage_onnx_file_names_the_file(index_dir, tmp_path):
    export = _export(tmp_path / "export", b"this is not a protobuf \x00\xff" * 20)
    before = _tree(export)
    proc = _localize(index_dir, "--runtime", "onnx", "--export", str(export))
    refused(proc, f"{export / 'cloud.onnx'}: ONNX Runtime cannot load")
    assert _tree(export) == before


# ---------------------------------------------------------------------------------------------- training


def test_a_full_disk_during_a_checkpoint_save_names_the_checkpoint(tiny_pnv, tmp_path):
    run_dir = tmp_path / "run"
    proc = run(
        "train.py",
        tiny_overrides(tiny_pnv, tmp_path, run_dir)
        + ["trainer.max_epochs=1", "+callbacks.full._target_=fault_helpers.FullDisk"],
    )
    line = refused(proc, f"cannot write checkpoint {run_dir / 'checkpoints'}/", "[Errno 28] No space left on device")
    assert line.startswith("train.py: error: ")
    assert not list((run_dir / "checkpoints").glob("*.ckpt")) and not list((run_dir / "checkpoints").glob(".*.tmp"))
    assert not (run_dir / "results.json").exists()


def test_an_unknown_lr_override_is_refused_naming_the_key_and_the_submodules(tiny_pnv, tmp_path):
    run_dir = tmp_path / "run"
    overrides = tiny_overrides(tiny_pnv, tmp_path, run_dir) + [
        "trainer.max_epochs=1",
        "+module.lr_overrides.imgae=1e-3",
    ]
    proc = run_hydra_main("train.py", overrides)
    refused(proc, "module.lr_overrides.imgae: unknown submodule", "cloud, image, fusion")
    assert not (run_dir / "checkpoints").exists() and not (tmp_path / "prepared").exists()  # refused before any work


def test_the_module_refuses_an_unknown_lr_override_and_skips_an_absent_branch():
    """Without Hydra too: the LightningModule names the key; a cloud-only model skips ``image``."""
    import torch.nn as nn

    from minklocpp.training.module import PlaceRecognitionModule

    class CloudOnly(nn.Module):
        descriptor_dims = {"cloud": 4}

        def __init__(self) -> None:
            super().__init__()
            self.cloud, self.image, self.fusion = nn.Linear(3, 4), None, None

    with pytest.raises(ValueError, match=r"module.lr_overrides.imgae: not a submodule of the network; it has cloud \("):
        PlaceRecognitionModule(CloudOnly(), lr_overrides={"imgae": 1e-3})
    with pytest.raises(ValueError, match=r"module.lr_overrides.forward: not a submodule"):
        PlaceRecognitionModule(CloudOnly(), lr_overrides={"forward": 1e-3})
    assert PlaceRecognitionModule(CloudOnly(), lr_overrides={"image": 1e-3}).lr_overrides == {"image": 1e-3}
