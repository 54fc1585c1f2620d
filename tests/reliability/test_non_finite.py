"""Case 4 of issue 25: NaN and inf are errors wherever a number is checked or produced.

Before: ``export.py`` of an all-NaN checkpoint logged "max |exported - eager| = 0" and exited 0
(``max(0.0, nan)`` is 0.0); ``localize.py --runtime onnx`` with a NaN-emitting export answered
``"matches": []``, exit 0; the place index trusted the fingerprint an unsigned ``manifest.json`` declares, so
an edited manifest let another model's export through. After: each of them exits 1 naming the checkpoint,
graph, export folder or head; evaluation refuses non-finite descriptors instead of scoring them, and
training stops at the first non-finite loss, naming the step and the heads.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch

from minklocpp.checkpoints import load_network, safe_load
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.metric import PlaceRecognitionMetric
from minklocpp.evaluation.protocol import NonFiniteDescriptorsError
from minklocpp.localization import ExactIndex, IndexMismatchError, Localizer, PlaceIndex
from minklocpp.localization.exported import sha256_bytes
from minklocpp.localization.localizer import NonFiniteDescriptorError, QueryPipeline, model_fingerprint
from minklocpp.losses.triplet import HeadStats, LossOutput, NonFiniteLossError, check_finite_loss
from minklocpp.tasks import export as export_task
from minklocpp.tasks.export import NonFiniteExportError, export_network, max_abs_difference
from run_helpers import digest, tree_digest
from tinyrun import run_hydra_main, run_main, tiny_overrides


class PoisonImageBranch(L.Callback):
    """Test only (loaded by the training subprocess): the image branch's weights become NaN before batch
    ``batch`` of epoch 0, so that step's fused and image losses are NaN and the cloud loss is not."""

    def __init__(self, batch: int = 0) -> None:
        self.batch = int(batch)

    def on_train_batch_start(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        batch,  # noqa: ANN001
        batch_idx: int,
    ) -> None:
        if trainer.current_epoch == 0 and batch_idx == self.batch:
            with torch.no_grad():
                for p in pl_module.net.image.parameters():
                    p.fill_(float("nan"))


def _ckpt(run: Path) -> Path:
    return run / json.loads((run / "results.json").read_text())["checkpoint"]


@pytest.fixture(scope="module")
def nan_checkpoint(trained_run, tmp_path_factory) -> Path:
    """The trained run's checkpoint with every floating-point weight and buffer of the network set to NaN."""
    _, run, _ = trained_run
    ckpt = safe_load(_ckpt(run))
    for k, v in ckpt["state_dict"].items():
        if k.startswith("net.") and v.is_floating_point():
            v.fill_(float("nan"))
    path = tmp_path_factory.mktemp("nan") / "checkpoints" / "nan.ckpt"
    path.parent.mkdir()
    torch.save(ckpt, path)
    return path


# --------------------------------------------------------------------------- export


def test_max_abs_difference_is_nan_aware() -> None:
    """Python's max() drops a NaN that comes second; the export's comparison does not."""
    assert max(0.0, float("nan")) == 0.0  # what the old running maximum did
    ref = [torch.zeros(1, 4)]
    assert max_abs_difference([torch.tensor([[0.0, 0.5, -0.25, 0.0]])], ref) == 0.5
    assert max_abs_difference([torch.tensor([[0.0, float("nan"), 0.0, 0.0]])], ref) == math.inf
    assert max_abs_difference([torch.tensor([[0.0, float("inf"), 0.0, 0.0]])], ref) == math.inf
    assert max_abs_difference([torch.zeros(1, 4)], [torch.tensor([[float("nan"), 0, 0, 0]])]) == math.inf


def test_export_of_a_nan_checkpoint_exits_1_naming_it(nan_checkpoint, trained_run) -> None:
    tmp, _, _ = trained_run
    out = nan_checkpoint.parent.parent / "export_out"
    proc = run_hydra_main(
        "export.py",
        [
            f"ckpt_path={nan_checkpoint}",
            f"out={out}",
            f"paths.log_dir={tmp / 'logs'}",
            f"hydra.run.dir={nan_checkpoint.parent.parent / 'export_run'}",
        ],
    )  # in-process: a refusal
    assert proc.returncode == 1, proc.stdout + proc.stderr[-3000:]
    assert f"export: {nan_checkpoint.resolve()}: the network's 'fused' descriptor" in proc.stderr
    assert "not finite (NaN or inf); nothing was exported" in proc.stderr
    assert "max |exported - eager|" not in proc.stdout + proc.stderr
    assert not out.exists()


def test_export_refuses_a_graph_that_emits_nan(trained_run, tmp_path, monkeypatch) -> None:
    """A finite network whose exported 'cloud_voxels' graph gives NaN (the runner replaced): refused, naming
    the graph and the output, before any file is written."""
    _, run, _ = trained_run
    net, meta = load_network(_ckpt(run))
    real = export_task._runner

    def runner(fmt: str, name: str, data: bytes):  # noqa: ANN202
        run_graph = real(fmt, name, data)
        if name != "cloud_voxels":
            return run_graph
        return lambda *xs: [torch.full_like(o, float("nan")) for o in run_graph(*xs)]

    monkeypatch.setattr(export_task, "_runner", runner)
    with pytest.raises(
        NonFiniteExportError,
        match=r"^export: run\.ckpt: the onnx graph 'cloud_voxels' emits non-finite values \(NaN or inf\) "
        r"in 'cloud_descriptor' on a \d+-point check cloud; nothing was exported$",
    ):
        export_network(net, meta.input_config, tmp_path / "out", checkpoint="run.ckpt")
    assert not (tmp_path / "out").exists()


# --------------------------------------------------------------------------- the localiser and the place index


def test_index_of_a_nan_checkpoint_exits_1_naming_it(nan_checkpoint, trained_run, tiny_pnv) -> None:
    tmp, _, _ = trained_run
    out = nan_checkpoint.parent.parent / "nan_index"
    proc = run_hydra_main(
        "index.py",
        tiny_overrides(tiny_pnv, tmp, nan_checkpoint.parent.parent / "index_run", data_only=True)
        + [f"ckpt_path={nan_checkpoint}", f"out={out}"],
    )  # in-process: a refusal
    assert proc.returncode == 1, proc.stdout + proc.stderr[-3000:]
    assert f"ckpt_path: {nan_checkpoint}: the 'fused' descriptors of " in proc.stderr
    assert (
        "database places are not finite (NaN or inf; the first: " in proc.stderr
        and "no index was written" in proc.stderr
    )
    assert not out.exists()


@pytest.fixture(scope="module")
def index_and_exports(trained_run, trained_index, tiny_pnv, tmp_path_factory) -> dict:
    """index.py of the trained run (records the probe), the run's ONNX export, and two bad exports:
    one whose graphs emit NaN (weights set to NaN, manifest hashes updated) and one of another model
    whose manifest declares the index's fingerprint."""
    import onnx
    from onnx import numpy_helper

    tmp, run, _ = trained_run
    work = tmp_path_factory.mktemp("nonfinite_index")
    ckpt = _ckpt(run)
    index = trained_index[0]  # index.py of the trained run (tests/conftest.py): read here, copied to change
    net, meta = load_network(ckpt)
    good = work / "good"
    export_network(net, meta.input_config, good, checkpoint=str(ckpt))
    nan = work / "nan_export"
    shutil.copytree(good, nan)
    manifest = json.loads((nan / "manifest.json").read_text())
    for name, entry in manifest["graphs"].items():
        model = onnx.load(str(nan / entry["file"]))
        for init in model.graph.initializer:
            arr = numpy_helper.to_array(init)
            if arr.dtype.kind == "f":
                init.CopyFrom(numpy_helper.from_array(np.full_like(arr, np.nan), init.name))
        data = model.SerializeToString()
        (nan / entry["file"]).write_bytes(data)
        entry["sha256"], entry["bytes"] = sha256_bytes(data), len(data)
    (nan / "manifest.json").write_text(json.dumps(manifest))
    other_net, _ = load_network(ckpt)
    with torch.no_grad():
        gen = torch.Generator().manual_seed(5)
        for p in other_net.parameters():
            p.add_(torch.randn(p.shape, generator=gen) * 0.05)
    forged = work / "forged"
    export_network(other_net, meta.input_config, forged, checkpoint="another model")
    m = json.loads((forged / "manifest.json").read_text())
    assert m["model_fingerprint"] != model_fingerprint(net)
    m["model_fingerprint"] = json.loads((index / "meta.json").read_text())[
        "model_fingerprint"
    ]  # the self-declared claim
    (forged / "manifest.json").write_text(json.dumps(m))
    rel = str(np.load(index / "elements.npz")["rel_paths"][0])
    return {"index": index, "good": good, "nan": nan, "forged": forged, "query": tiny_pnv["root"] / rel, "work": work}


def test_the_index_records_the_probe_and_the_real_export_passes(index_and_exports) -> None:
    ie = index_and_exports
    probe = json.loads((ie["index"] / "meta.json").read_text())["probe"]
    assert set(probe["outputs"]) == {"cloud+image", "cloud", "image"}
    assert set(probe["outputs"]["cloud+image"]) == {"fused", "cloud", "image"} and set(probe["outputs"]["cloud"]) == {
        "cloud"
    }
    loc = Localizer.load(ie["index"], runtime="onnx", export_dir=ie["good"])
    assert loc.localize(cloud=ie["query"], k=1).matches[0].distance < 1e-3
    proc = run_main(
        "localize.py",
        [
            "--index",
            str(ie["index"]),
            "--cloud",
            str(ie["query"]),
            "--runtime",
            "onnx",
            "--export",
            str(ie["good"]),
            "--json",
            "-k",
            "1",
        ],
    )  # in-process (tests/test_localization.py runs its command line)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["matches"][0]["distance"] < 1e-3


@pytest.mark.parametrize("which", ["nan", "forged"])
def test_localize_refuses_a_nan_export_and_another_models_export(index_and_exports, which: str) -> None:
    """A NaN-emitting export (its hashes consistent with its manifest) and another model's export whose
    manifest declares the index's fingerprint: exit 1 naming the export folder; nothing is answered."""
    ie = index_and_exports
    export = ie[which]
    before = tree_digest(export)
    proc = run_main(
        "localize.py",
        [
            "--index",
            str(ie["index"]),
            "--cloud",
            str(ie["query"]),
            "--runtime",
            "onnx",
            "--export",
            str(export),
            "--json",
        ],
    )
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert proc.stdout == ""  # no "matches": [] answer
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith(
        f"localize: the ONNX export {export} is not the model that built the index: its voxel and image graphs "
    ), last
    if which == "nan":
        assert "emit a non-finite 'fused' descriptor (NaN or inf) for the probe query (cloud+image)" in last
    else:
        assert (
            "give a 'fused' descriptor" in last
            and "away from the index's model on the probe query (cloud+image" in last
        )
    assert "export the checkpoint" in last and "src/export.py" in last
    assert tree_digest(export) == before
    with pytest.raises(IndexMismatchError, match="is not the model that built the index"):
        Localizer.load(ie["index"], runtime="onnx", export_dir=export)


def test_an_index_without_a_probe_refuses_an_export(index_and_exports, tmp_path) -> None:
    ie = index_and_exports
    old = tmp_path / "old_index"
    shutil.copytree(ie["index"], old)
    meta = json.loads((old / "meta.json").read_text())
    del meta["probe"]  # an index of the previous version
    (old / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(
        IndexMismatchError,
        match=r"records no probe descriptors \(it was built by an earlier version\).*rebuild the index",
    ):
        Localizer.load(old, runtime="onnx", export_dir=ie["good"])
    assert Localizer.load(old).localize(cloud=ie["query"], k=1).matches  # the PyTorch runtime checks the real weights


class _NaNNet(torch.nn.Module):
    """A stand-in cloud model whose descriptor is NaN."""

    descriptor_dims = {"cloud": 4}

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.full((4,), float("nan")))

    def forward(self, batch):  # noqa: ANN001, ANN201
        w = self.w

        class _Out:
            def as_dict(self) -> dict:
                return {"cloud": w.detach()[None]}

        return _Out()


def test_a_non_finite_query_descriptor_is_refused_naming_the_model() -> None:
    net = _NaNNet()
    index = PlaceIndex.build(
        {"cloud": np.eye(3, 4, dtype=np.float32)},
        np.zeros((3, 2)),
        ["r"] * 3,
        ["a", "b", "c"],
        ExactIndex(),
        {"model_fingerprint": model_fingerprint(net)},
    )
    loc = Localizer(net, index, QueryPipeline(0.05, None, None), model_name="the checkpoint /runs/x/last.ckpt")
    cloud = np.random.default_rng(0).normal(0, 0.3, (500, 3)).clip(-1, 1)
    with pytest.raises(
        NonFiniteDescriptorError,
        match=r"^the checkpoint /runs/x/last.ckpt gave a non-finite 'cloud' descriptor \(NaN or inf\) "
        r"for this query; no match is reported",
    ):
        loc.localize(cloud=cloud, check_input=False)


# --------------------------------------------------------------------------- evaluation


def test_the_metric_refuses_non_finite_descriptors_naming_the_head() -> None:
    positions = np.c_[np.arange(6.0) * 100, np.zeros(6)]
    layout = EvalLayout.from_positions(
        np.array([0, 0, 0, 1, 1, 1]), np.r_[positions[:3], positions[:3]], np.array([0, 0, 0, 1, 1, 1]) == 1
    )
    metric = PlaceRecognitionMetric(layout, ("fused", "cloud"))
    good = torch.randn(6, 4, generator=torch.Generator().manual_seed(0))
    bad = good.clone()
    bad[4, 2] = float("nan")
    metric.update({"fused": good, "cloud": bad}, torch.arange(6))
    with pytest.raises(
        NonFiniteDescriptorsError,
        match=r"^the 'cloud' descriptors of 1 of 6 evaluation elements are not finite \(NaN or inf; "
        r"the first is element 4: .*\); the run is refused, not scored$",
    ):
        metric.compute()


def test_eval_of_a_nan_checkpoint_exits_1_naming_the_head_and_writes_no_results(
    nan_checkpoint, trained_run, tiny_pnv
) -> None:
    tmp, _, _ = trained_run
    out = nan_checkpoint.parent.parent / "eval_out"
    proc = run_hydra_main(
        "eval.py", tiny_overrides(tiny_pnv, tmp, out) + [f"ckpt_path={nan_checkpoint}"]
    )  # in-process: a refusal
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert f"ckpt_path: {nan_checkpoint}: the 'fused' descriptors of " in proc.stderr
    assert "are not finite (NaN or inf; the first is element 0: " in proc.stderr
    assert "the run is refused, not scored; no results were written" in proc.stderr
    assert not (out / "results.json").exists() and not (out / "descriptors.npz").exists()


# --------------------------------------------------------------------------- training


def test_check_finite_loss_names_the_heads_and_the_step() -> None:
    def stats(v: float) -> HeadStats:
        return HeadStats(torch.tensor(v), 4, 2, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0)

    weights = {"fused": 0.5, "cloud": 0.5, "image": 0.0}
    check_finite_loss(LossOutput(torch.tensor(0.3), {"fused": stats(0.2), "cloud": stats(0.4)}, weights), "step 0")
    check_finite_loss(LossOutput(None, {}, weights), "step 0")
    out = LossOutput(
        torch.tensor(float("nan")),
        {"fused": stats(0.2), "cloud": stats(float("nan")), "image": stats(float("inf"))},
        weights,
    )
    with pytest.raises(
        NonFiniteLossError,
        match=r"^training stopped: the loss is nan at step 7 \(epoch 1, batch 2\); the non-finite head loss: "
        r"'cloud' \(weight 0.5, loss nan\), 'image' \(weight 0, loss inf\)\. No step was taken",
    ):
        check_finite_loss(out, "step 7 (epoch 1, batch 2)")


@pytest.mark.parametrize("split", [None, 4], ids=["automatic", "staged"])
def test_training_stops_at_a_non_finite_loss_naming_the_step_and_heads(trained_run, tiny_pnv, tmp_path, split) -> None:
    """The image branch turned NaN before the first batch: the run exits 1 at step 0 naming the fused and
    image heads (not the cloud head), and no checkpoint holds a NaN."""
    tmp, _, _ = trained_run
    run = tmp_path / "run"
    extra = [] if split is None else [f"module.batch_split_size={split}"]
    proc = run_hydra_main(
        "train.py",
        tiny_overrides(tiny_pnv, tmp, run)
        + extra
        + [  # in-process: stops at step 0
            "trainer.max_epochs=1",
            "+callbacks.poison._target_=test_non_finite.PoisonImageBranch",
            "+callbacks.poison.batch=0",
        ],
    )
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-3000:]
    msg = "training stopped: the loss is nan at step 0 (epoch 0, batch 0); the non-finite head loss: 'fused' (weight "
    assert msg in proc.stderr, proc.stderr[-3000:]
    line = next(x for x in proc.stderr.splitlines() if msg in x)
    assert "'image' (weight" in line and "'cloud'" not in line
    assert not (run / "results.json").exists()
    ckpts = list((run / "checkpoints").glob("*.ckpt")) if (run / "checkpoints").is_dir() else []
    for c in ckpts:  # nothing NaN was saved
        state = safe_load(c)["state_dict"]
        assert all(bool(torch.isfinite(v).all()) for v in state.values() if v.is_floating_point()), (c, digest(c))
