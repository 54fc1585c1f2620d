"""The accounting of ``benchmarks/investigations/sparse_conv_floor.py``, checked against FLOPs counted on a real step.

The floor's ``gemms`` part must issue exactly the matrix products of the torch backend's k > 1 convolutions.
Those are counted with FlopCounterMode as the products of a real forward + backward, less those of the same
step with the convolutions stood in for. The stand-ins must leave every other layer's forward and backward in
place.
"""

from __future__ import annotations

import sys
from collections.abc import Callable

import torch
from tinydata import REPO
from torch.utils.flop_counter import FlopCounterMode

from minklocpp.models.cloud import MinkFPN
from minklocpp.sparse import SparseTensor, StridedConv3d, SubmanifoldConv3d, TransposedConv3d

sys.path.insert(0, str(REPO / "benchmarks"))
sys.path.insert(0, str(REPO / "benchmarks" / "investigations"))
import sparse_conv_floor as floor  # noqa: E402


def _addmm_inplace(self_shape: tuple, a_shape: tuple, b_shape: tuple, *args: object, **kwargs: object) -> int:
    """FlopCounterMode has no formula for the in-place ``addmm_`` (the weight gradients use it)."""
    return 2 * a_shape[0] * a_shape[1] * b_shape[1]


def _flops(fn: Callable[[], None]) -> int:
    with FlopCounterMode(display=False, custom_mapping={torch.ops.aten.addmm_: _addmm_inplace}) as counter:
        fn()
    return counter.get_total_flops()


def _model(backend: object) -> MinkFPN:
    torch.manual_seed(0)
    return MinkFPN(out_channels=16, planes=(8, 16, 16), backend=backend)


def test_gemm_replay_issues_exactly_the_convolutions_products() -> None:
    coords, feats = floor.make_batch(2, 600, seed=3)
    recorder = floor._Recorder()
    real = _flops(lambda: floor._step(_model(recorder), coords, feats, 2, None))
    free_model, reused = _model(floor._ConvsFree()), SparseTensor.from_batch(coords, feats, 2)
    floor._step(free_model, coords, feats, 2, reused)  # builds the coarse sets, as the benchmark's warm-up does
    stood_in = _flops(lambda: floor._step(free_model, coords, feats, 2, reused))
    replay = _flops(floor._gemm_replay(recorder.records))

    convs = [
        m
        for m in free_model.modules()
        if isinstance(m, (StridedConv3d, TransposedConv3d)) or (isinstance(m, SubmanifoldConv3d) and m.kernel_size > 1)
    ]
    assert len(recorder.records) == len(convs) == 11  # conv0, 3 strided, 2 per block at 3 strides, 1 transposed
    assert stood_in > 0  # the 1x1 convolutions stay real
    assert replay == real - stood_in
    assert replay == floor.gemm_flops(recorder.records)


def test_stand_ins_keep_every_other_layers_backward() -> None:
    coords, feats = floor.make_batch(2, 600, seed=3)
    model, reused = _model(floor._ConvsFree()), SparseTensor.from_batch(coords, feats, 2)
    for _ in range(2):  # the second step runs on the cached coarse sets
        floor._step(model, coords, feats, 2, reused)
        missing = [name for name, p in model.named_parameters() if p.grad is None]
        assert missing == []
