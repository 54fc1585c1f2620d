"""Export round trips: ONNX (run by ONNX Runtime) and TorchScript descriptors equal the eager network's
within 1e-4 on clouds of several sizes, synthetic and real, and the export folder's manifest."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from minklocpp.data.formats import DataFormatError, read_ply_xyz
from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.data.kitti import kitti_preprocessor, preprocess_kitti_scan
from minklocpp.localization.exported import ExportedModel
from minklocpp.localization.localizer import model_fingerprint
from minklocpp.models.export import CloudGraph, to_onnx
from minklocpp.io import ARTEFACT_MARKER, read_marker
from minklocpp.tasks.export import eager_descriptors, export_network, surface_cloud
from tinydata import CONF

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, for the real-data helpers
import realdata  # noqa: E402

TOL = 1e-4
INPUTS = {"quantization_step": 0.01, "max_points": 4096, "image_size": [32, 48]}  # a checkpoint's input_config
PIPELINE = InputPipeline.from_dict(INPUTS, "INPUTS")
SIZES = (4096, 900, 150)


def _net(overrides: list[str]) -> torch.nn.Module:
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=overrides + ["data=oxford", "data.root=/x"])
    torch.manual_seed(0)
    net = hydra.utils.instantiate(cfg.model)
    gen = torch.Generator().manual_seed(1)
    for m in net.modules():  # trained-looking batch-norm statistics, so eval mode is not the identity
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            m.running_mean.copy_(torch.rand(m.running_mean.shape, generator=gen) * 0.2 - 0.1)
            m.running_var.copy_(torch.rand(m.running_var.shape, generator=gen) + 0.5)
    return net.eval()


@pytest.fixture(scope="module")
def net() -> torch.nn.Module:
    return _net([])


@pytest.fixture(scope="module")
def onnx_dir(net: torch.nn.Module, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("export") / "onnx"
    export_network(net, INPUTS, out, "onnx", primary="fused")
    return out


def _image(seed: int) -> torch.Tensor:
    return torch.randn(1, 3, *INPUTS["image_size"], generator=torch.Generator().manual_seed(seed))


def _worst(got: dict[str, np.ndarray], ref: dict[str, torch.Tensor]) -> float:
    assert set(got) == set(ref)
    return max(float(np.abs(got[k] - ref[k][0].numpy()).max()) for k in ref)


def test_onnx_descriptors_equal_eager_on_several_sizes(net, onnx_dir) -> None:
    model = ExportedModel.load(onnx_dir, threads=1)
    for i, n in enumerate(SIZES + (6000,)):  # 6000: more points than any check of the export used
        points, image = surface_cloud(n, seed=10 + i), _image(i)
        ref = eager_descriptors(net, points, image, PIPELINE)
        assert _worst(model.describe(points, image[0].numpy()), ref) <= TOL
        cloud_only = model.describe(points=points)
        assert set(cloud_only) == {"cloud"}
        assert np.abs(cloud_only["cloud"] - ref["cloud"][0].numpy()).max() <= TOL


def test_onnx_voxel_graph_takes_duplicates(net, onnx_dir) -> None:
    import onnxruntime as ort

    session = ort.InferenceSession(str(onnx_dir / "cloud_voxels.onnx"))
    points = surface_cloud(2000, seed=3)
    voxels = np.floor(points / np.float32(INPUTS["quantization_step"])).astype(np.int64)
    assert np.unique(voxels, axis=0).shape[0] < voxels.shape[0]  # the cloud has duplicate voxels
    ref = eager_descriptors(net, points, None, PIPELINE)["cloud"][0].numpy()
    got = session.run(None, {"voxels": voxels[::-1].copy()})[0][0]  # any order
    assert np.abs(got - ref).max() <= TOL


def test_voxel_graphs_serve_another_quantiser(net, tmp_path) -> None:
    """A pipeline with a metric quantiser: only the voxel graphs are exported, fed with its cells."""
    from minklocpp.data.quantize import MetricVoxelQuantizer, spec_of

    quantizer = MetricVoxelQuantizer(voxel_m=0.5, scale_m=50.0)
    export_network(net, {**INPUTS, "quantizer": spec_of(quantizer)}, tmp_path, "onnx", check_points=(800, 200))
    model = ExportedModel.load(tmp_path, threads=1)
    assert set(model.sessions) == {"cloud_voxels", "image", "fused_voxels"}
    points, image = surface_cloud(1200, seed=5), _image(5)
    ref = eager_descriptors(net, points, image, InputPipeline(0.01, quantizer=quantizer))
    assert _worst(model.describe(voxels=quantizer(points), image=image[0].numpy()), ref) <= TOL
    with pytest.raises(ValueError, match="give voxels"):
        model.describe(points=points)


def test_manifest_records_pipeline_fingerprint_and_files(net, onnx_dir) -> None:
    manifest = json.loads((onnx_dir / "manifest.json").read_text())
    assert manifest["model_fingerprint"] == model_fingerprint(net)
    assert manifest["descriptor_dims"] == {"fused": 256, "cloud": 128, "image": 128}
    assert InputPipeline.from_dict(manifest["input_pipeline"], "manifest") == PIPELINE
    assert (
        manifest["input_pipeline"] == PIPELINE.to_dict()
    )  # the versioned schema, as the index and checkpoints store it
    assert ExportedModel.load(onnx_dir, threads=1).input_pipeline == PIPELINE
    assert set(manifest["input_format"]) == {"points", "voxels", "image", "batch"}
    assert set(manifest["graphs"]) == {"cloud", "cloud_voxels", "image", "fused", "fused_voxels"}
    assert max(manifest["check"]["max_abs_diff"].values()) <= TOL
    listed = [e["file"] for e in manifest["graphs"].values()] + ["manifest.json"]
    assert sorted(p.name for p in onnx_dir.iterdir()) == sorted(listed + [ARTEFACT_MARKER])
    assert read_marker(onnx_dir) == {
        **read_marker(onnx_dir),
        "kind": "export",
        "format": "onnx",
        "files": sorted(listed),
    }


def test_a_changed_file_is_refused(onnx_dir, tmp_path) -> None:
    copy = tmp_path / "copy"
    copy.mkdir()
    for p in onnx_dir.iterdir():
        (copy / p.name).write_bytes(p.read_bytes())
    data = bytearray((copy / "image.onnx").read_bytes())
    data[-1] ^= 1
    (copy / "image.onnx").write_bytes(bytes(data))
    with pytest.raises(DataFormatError, match="SHA-256"):
        ExportedModel.load(copy)


def test_torchscript_descriptors_equal_eager(net, tmp_path) -> None:
    export_network(net, INPUTS, tmp_path, "torchscript")
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert "code" in manifest["trust"]
    fused = torch.jit.load(str(tmp_path / "fused.pt"))  # written by this test: trusted
    for i, n in enumerate(SIZES):
        points, image = surface_cloud(n, seed=20 + i), _image(20 + i)
        ref = eager_descriptors(net, points, image, PIPELINE)
        with torch.no_grad():
            got = fused(torch.from_numpy(points), image)
        got = {"fused": got[0][0].numpy(), "cloud": got[1][0].numpy(), "image": got[2][0].numpy()}
        assert _worst(got, ref) <= TOL


@pytest.mark.parametrize(
    ("pooling", "extra"),
    [
        ("mac", []),
        ("netvlad", []),
        ("gem", ["model.cloud.normalize=true"]),
        ("netvlad", ["model.cloud.normalize=true"]),
    ],
)
def test_cloud_graph_of_other_poolings(pooling: str, extra: list[str]) -> None:
    import onnxruntime as ort

    net = _net(["modality=cloud", f"cloud_pooling={pooling}", *extra])
    graph = CloudGraph(net.cloud, 0.01).eval()
    session = ort.InferenceSession(to_onnx(graph, "cloud", (torch.from_numpy(surface_cloud(1000, seed=0)),)))
    for n in (1500, 300):
        points = surface_cloud(n, seed=n)
        ref = eager_descriptors(net, points, None, PIPELINE)["cloud"][0].numpy()
        assert np.abs(session.run(None, {"points": points})[0][0] - ref).max() <= TOL


@pytest.mark.network
def test_real_velodyne_scan_round_trips(net, onnx_dir) -> None:
    """Two real HDL-32E scans, made into submaps by the KITTI preprocessing, through the ONNX export."""
    model = ExportedModel.load(onnx_dir, threads=1)
    for i, ply in enumerate(realdata.hdl32_files()[:2]):
        submap = preprocess_kitti_scan(read_ply_xyz(ply)[:, :3].astype(np.float64), kitti_preprocessor(), 0, i)
        points = submap.astype(np.float32)
        assert points.shape == (4096, 3)
        image = _image(30 + i)
        ref = eager_descriptors(net, points, image, PIPELINE)
        assert _worst(model.describe(points, image[0].numpy()), ref) <= TOL
