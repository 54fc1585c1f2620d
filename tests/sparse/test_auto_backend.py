"""AutoBackend (sparse_backend=auto): the faster candidate at each thread count, measured once per machine and
cached; the torch backend where the fused kernels cannot be built, lack the instructions, or fail the self-check
(simulated); what ran is recorded; a checkpoint trained with fused_cpu loads and runs under the torch backend."""

from __future__ import annotations

import json

import pytest
import torch
from sparse_helpers import random_voxels

from minklocpp.checkpoints import META_KEY, CheckpointMeta, load_network
from minklocpp.models.cloud import MinkFPN
from minklocpp.run_dir import RunDir
from minklocpp.sparse import AutoBackend, SparseTensor, TorchBackend, auto_backend, fused_backend, segment_mean
from minklocpp.sparse.fused_backend import FusedCpuBackend


@pytest.fixture
def fresh(monkeypatch: pytest.MonkeyPatch) -> None:
    """No self-check result from earlier tests."""
    monkeypatch.setattr(auto_backend, "_fused_checks", {})


@pytest.fixture
def fused_ok(fresh) -> None:
    try:
        fused_backend.kernels()
    except RuntimeError as error:
        pytest.skip(str(error))


def _measured(monkeypatch: pytest.MonkeyPatch, ms: dict[str, float]) -> list[dict]:
    calls: list[dict] = []

    def fake(backends: dict) -> dict[str, float]:
        calls.append(dict(backends))
        return {name: ms[name] for name in backends}

    monkeypatch.setattr(auto_backend, "measure", fake)
    return calls


def _conv(backend) -> torch.Tensor:
    coords, feats = random_voxels(1, 10, 0.3, seed=4, channels=16, dtype=torch.float32)
    weight = torch.randn(27, 16, 32, generator=torch.Generator().manual_seed(0))
    return backend.submanifold_conv(SparseTensor.from_batch(coords, feats), weight, 3).F


def test_the_faster_backend_is_chosen_per_thread_count_and_cached(fused_ok, monkeypatch, tmp_path) -> None:
    calls = _measured(monkeypatch, {"torch": 10.0, "fused_cpu": 4.0})
    cache = tmp_path / "cache.json"
    auto = AutoBackend(cache_file=str(cache))  # the tests run at 1 thread (conftest)
    assert [sorted(c) for c in calls] == [["fused_cpu", "torch"]]
    assert auto.choices[1]["backend"] == "fused_cpu" and auto.choices[1]["source"] == "measured now"
    assert auto.backend_for(1) is auto.fused
    assert torch.equal(_conv(auto), _conv(auto.fused))

    again = AutoBackend(cache_file=str(cache))
    assert len(calls) == 1 and again.choices[1]["source"] == f"cached in {cache}"
    assert again.choices[1]["ms"] == {"torch": 10.0, "fused_cpu": 4.0}
    again.backend_for(2)  # threads=auto moved to 2 threads: a new measurement, a second cache entry
    assert len(calls) == 2
    keys = sorted(json.loads(cache.read_text()))
    assert len(keys) == 2 and "| 1 threads |" in keys[0] and "| 2 threads |" in keys[1]
    assert f"kernels {fused_backend.source_hash()}" in keys[0] and torch.__version__ in keys[0]


def test_the_torch_backend_is_chosen_where_it_measures_faster(fused_ok, monkeypatch) -> None:
    _measured(monkeypatch, {"torch": 3.0, "fused_cpu": 4.0})
    auto = AutoBackend(cache_file="")
    assert auto.choices[1]["backend"] == "torch"
    assert torch.equal(_conv(auto), _conv(TorchBackend()))


def test_without_a_compiler_the_torch_backend_runs_unmeasured(fresh, monkeypatch, caplog) -> None:
    calls = _measured(monkeypatch, {"torch": 1.0})

    def no_compiler() -> None:
        raise RuntimeError("FusedCpuBackend could not compile cpu_kernels.cpp (c++: not found)")

    monkeypatch.setattr(fused_backend, "kernels", no_compiler)
    with caplog.at_level("INFO", logger="minklocpp.sparse.auto_backend"):
        auto = AutoBackend(cache_file="")
    assert calls == [] and auto.fused is None and "could not compile" in auto.fused_problem
    assert auto.choices[1] == {"backend": "torch", "isa": None, "ms": {}, "source": "the only candidate"}
    assert "the fused CPU kernels are left out (FusedCpuBackend could not compile" in caplog.text
    assert "sparse_backend=auto: torch at 1 thread (the only candidate)" in caplog.text
    assert torch.equal(_conv(auto), _conv(TorchBackend()))


def test_without_the_instructions_the_torch_backend_runs(fused_ok, monkeypatch) -> None:
    _measured(monkeypatch, {"torch": 1.0})
    monkeypatch.setattr(fused_backend, "_kernels", None)
    monkeypatch.setattr(fused_backend, "_unavailable", None)
    monkeypatch.setattr(fused_backend, "_supported", lambda module: ())
    auto = AutoBackend(cache_file="")
    assert auto.fused is None and "has neither" in auto.fused_problem
    assert auto.choices[1]["backend"] == "torch"


def test_a_backend_that_fails_the_self_check_is_left_out(fused_ok, monkeypatch) -> None:
    class Off(TorchBackend):  # a kernel with a bug: every output 0.1 % too large
        def submanifold_conv(self, x, weight, kernel_size):
            y = super().submanifold_conv(x, weight, kernel_size)
            return y.replace_feats(y.F * 1.001)

    assert auto_backend.self_check(FusedCpuBackend()) is None
    problem = auto_backend.self_check(Off())
    assert problem is not None and problem.startswith("output differs from the torch backend's by")
    _measured(monkeypatch, {"torch": 10.0, "fused_cpu": 1.0})
    monkeypatch.setattr(auto_backend, "self_check", lambda backend: "weight gradient 2 differs")
    auto = AutoBackend(cache_file="")
    assert auto.choices[1]["backend"] == "torch" and auto.fused_problem == "weight gradient 2 differs"


def test_the_choice_leaves_the_global_random_stream_alone(fused_ok, monkeypatch) -> None:
    torch.manual_seed(5)
    expected = torch.rand(3)
    torch.manual_seed(5)
    AutoBackend(cache_file="")  # self-check and a real (short) measurement
    assert torch.equal(torch.rand(3), expected)


def test_the_record_names_what_ran(fused_ok, monkeypatch, tmp_path) -> None:
    _measured(monkeypatch, {"torch": 10.0, "fused_cpu": 4.0})
    net = MinkFPN(out_channels=32, backend=AutoBackend(cache_file=""))
    path = RunDir(tmp_path).write_sparse_backend(auto_backend.backend_record(net))
    record = json.loads(path.read_text())
    assert path.name == "sparse_backend.json" and record["configured"] == ["AutoBackend()"]
    assert record["auto"]["1"]["backend"] == "fused_cpu" and record["auto"]["1"]["isa"] in fused_backend.ISAS
    assert auto_backend.backend_record(MinkFPN(out_channels=32, backend=FusedCpuBackend(isa="avx2")))["configured"] == [
        "FusedCpuBackend(isa='avx2')"
    ]


def test_a_checkpoint_trained_with_fused_cpu_loads_and_runs_under_the_torch_backend(
    fused_ok, monkeypatch, tmp_path
) -> None:
    config = {
        "_target_": "minklocpp.models.cloud.MinkFPN",
        "out_channels": 32,
        "planes": [32, 32, 32],
        "backend": {"_target_": "minklocpp.sparse.FusedCpuBackend"},
    }
    coords, _ = random_voxels(2, 16, 0.2, seed=3)
    feats = torch.ones(coords.shape[0], 1)

    def descriptor(net: torch.nn.Module) -> torch.Tensor:
        y = net(SparseTensor.from_batch(coords, feats))
        return segment_mean(y.F, y.batch_index, y.batch_size)

    torch.manual_seed(0)
    net = MinkFPN(out_channels=32, planes=[32, 32, 32], backend=FusedCpuBackend())
    optimizer = torch.optim.SGD(net.parameters(), lr=0.1)
    descriptor(net).pow(2).sum().backward()  # one training step with the fused kernels
    optimizer.step()
    path = tmp_path / "fused.ckpt"
    torch.save(
        {
            "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()},
            META_KEY: CheckpointMeta(model_config=config).to_dict(),
        },
        path,
    )

    # another machine: no kernels there (the torch backend's code runs), or the config's backend replaced
    monkeypatch.setattr(fused_backend, "_kernels", None)
    monkeypatch.setattr(fused_backend, "_unavailable", None)
    monkeypatch.setattr(fused_backend, "_supported", lambda module: ())
    with pytest.warns(RuntimeWarning, match="the torch backend's code runs"):
        loaded, _ = load_network(path)
    plain = MinkFPN(out_channels=32, planes=[32, 32, 32], backend=TorchBackend())
    plain.load_state_dict(net.state_dict())
    net.eval()
    plain.eval()
    with torch.no_grad():
        torch.testing.assert_close(descriptor(loaded), descriptor(plain), rtol=0, atol=0)
        monkeypatch.undo()
        torch.testing.assert_close(descriptor(net), descriptor(plain), rtol=1e-5, atol=1e-6)


def test_the_probe_runs_inside_validations_inference_mode(fused_ok) -> None:
    """threads=auto may move to a new thread count during validation: the first convolution there decides."""
    with torch.inference_mode():
        assert auto_backend.self_check(FusedCpuBackend()) is None
        ms = auto_backend.measure({"torch": TorchBackend()}, rounds=1)
    assert list(ms) == ["torch"] and ms["torch"] > 0
