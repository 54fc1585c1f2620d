"""The localiser refuses a query cloud whose point count or spread is not that of the submaps the
model was trained and indexed on (a float32 / float64 mix-up)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from minklocpp.data.formats import DataFormatError, read_cloud_bin, write_cloud_bin
from minklocpp.localization import ExactIndex, Localizer, PlaceIndex
from minklocpp.localization.localizer import (
    QueryCheck,
    QueryPipeline,
    cloud_spread,
    index_cloud_stats,
    model_fingerprint,
)


class _CloudNet(torch.nn.Module):
    """A stand-in network (the checks run before it): a fixed 4-d cloud descriptor."""

    descriptor_dims = {"cloud": 4}

    def __init__(self) -> None:
        super().__init__()
        self.w = torch.nn.Parameter(torch.ones(4))

    def forward(self, batch):  # noqa: ANN001, ANN201
        class _Out:
            def __init__(self, v: torch.Tensor) -> None:
                self.v = v

            def as_dict(self) -> dict:
                return {"cloud": self.v}

        return _Out(self.w.detach()[None])


def _submap(rng: np.random.Generator, n: int = 2048) -> np.ndarray:
    """A cloud normalised like a PointNetVLAD submap (centred, in [-1, 1], spread about 0.5)."""
    pts = rng.normal(0, 0.35, (n, 3))
    return np.clip(pts - pts.mean(axis=0), -1, 1)


@pytest.fixture
def localizer(tmp_path):
    rng = np.random.default_rng(0)
    db = []
    for i in range(6):
        p = tmp_path / "db" / f"{i}.bin"
        write_cloud_bin(p, _submap(rng, 4096))
        db.append(p)
    net = _CloudNet()
    meta = {"model_fingerprint": model_fingerprint(net), "cloud": index_cloud_stats(db, 4096)}
    index = PlaceIndex.build(
        {"cloud": np.eye(6, 4, dtype=np.float32)}, np.zeros((6, 2)), ["r"] * 6, [str(p) for p in db], ExactIndex(), meta
    )
    return Localizer(net, index, QueryPipeline(0.05, None, None)), rng, tmp_path


def test_a_float32_bin_read_as_float64_is_refused(localizer):
    """Before: a cloud of 2048 points within |x| < 0.004 got a confident answer. After: DataFormatError
    naming the file, the count, the training data and the float32 hint."""
    loc, rng, tmp = localizer
    path = tmp / "query_float32.bin"
    path.write_bytes(_submap(rng, 4096).astype("<f4").tobytes())
    from minklocpp.localization.localizer import read_query_cloud

    pts = read_query_cloud(path)
    assert (
        pts.shape == (2048, 3) and np.abs(pts).max() < 0.01
    )  # what the mix-up looks like: half the points, all near 0
    with pytest.raises(DataFormatError, match=rf"{path}: 2048 points .*4096-point submaps.*float32 file"):
        loc.localize(cloud=path)


def test_a_float64_file_read_as_float32_is_refused(localizer):
    """The other mix-up: twice the points, and garbage (NaN, out of range, or the wrong count/spread)."""
    loc, rng, tmp = localizer
    path = tmp / "query_float64.bin"
    write_cloud_bin(path, _submap(rng, 4096))
    with np.errstate(invalid="ignore"):
        pts = read_cloud_bin(path, None, dtype="float32")
    assert pts.shape == (8192, 3)
    with pytest.raises(DataFormatError, match="^query cloud: "):
        loc.localize(cloud=pts)


def test_a_tiny_cloud_with_the_right_count_is_refused_by_its_spread(localizer):
    loc, rng, _ = localizer
    with pytest.raises(DataFormatError, match=r"query cloud: spread 0\.00\d+ of 4096 points is outside"):
        loc.localize(cloud=_submap(rng, 4096) * 0.005)


def test_a_clean_query_passes_and_the_check_can_be_turned_off(localizer):
    loc, rng, tmp = localizer
    assert loc.localize(cloud=_submap(rng, 4096), k=2).used == "cloud"
    assert loc.localize(cloud=_submap(rng, 2048) * 0.005, k=2, check_input=False).used == "cloud"


def test_an_index_without_recorded_stats_still_refuses_a_collapsed_cloud():
    check = QueryCheck.from_meta({})
    assert check.num_points is None
    with pytest.raises(DataFormatError, match="spread"):
        check(np.random.default_rng(1).uniform(-0.004, 0.004, (2048, 3)), "q.bin")
    pts = np.random.default_rng(2).uniform(-1, 1, (4096, 3))
    assert check(pts, "q.bin") is pts and 0.8 < cloud_spread(pts) < 1.1
