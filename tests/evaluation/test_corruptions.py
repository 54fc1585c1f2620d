"""Each corruption does what it says on small hand-made inputs; the fallback gives the
single-modality result exactly."""

from __future__ import annotations

import numpy as np
import pytest

from minklocpp.evaluation import corruptions as C
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import evaluate
from minklocpp.evaluation.robustness import evaluate_corrupted, fallback_descriptor


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


@pytest.fixture
def img():
    x = np.zeros((8, 10, 3), dtype=np.uint8)
    x[:, 5:] = 200  # a vertical edge
    x[0, 0] = [10, 20, 30]
    return x


@pytest.fixture
def grid():
    """A 21 x 21 grid of points in the XY plane over z in {-0.5, 0.5}: (882, 3)."""
    g = np.linspace(-1, 1, 21)
    xx, yy = np.meshgrid(g, g)
    base = np.c_[xx.ravel(), yy.ravel()]
    return np.concatenate([np.c_[base, np.full(len(base), z)] for z in (-0.5, 0.5)])


def test_image_missing_and_black(img):
    assert C.ImageMissing().image(img, rng()) is None
    black = C.ImageBlack().image(img, rng())
    assert black.shape == img.shape and black.dtype == np.uint8 and not black.any()
    pts = np.zeros((4, 3))
    assert C.ImageMissing()(pts, img, rng())[0] is pts  # the cloud is untouched


def test_image_dark_formula(img):
    out = C.ImageDark(factor=0.5, gamma=2.0, noise=0.0).image(img, rng())
    expect = np.rint((img / 255.0) ** 2 * 0.5 * 255.0).astype(np.uint8)
    assert np.array_equal(out, expect)
    assert out[0, 7, 0] == round((200 / 255) ** 2 * 0.5 * 255)
    noisy = C.ImageDark(factor=1.0, gamma=1.0, noise=5.0).image(np.full((50, 50, 3), 128, np.uint8), rng())
    assert abs(noisy.astype(float).std() - 5.0) < 0.5


def test_image_noise_and_blur(img):
    noisy = C.ImageNoise(sigma=20.0).image(np.full((64, 64, 3), 128, np.uint8), rng())
    assert abs(noisy.astype(float).mean() - 128) < 1.0 and abs(noisy.astype(float).std() - 20.0) < 1.0
    clipped = C.ImageNoise(sigma=100.0).image(np.full((8, 8, 3), 250, np.uint8), rng())
    assert clipped.max() <= 255 and clipped.dtype == np.uint8
    flat = np.full((9, 9, 3), 77, np.uint8)
    assert np.array_equal(C.ImageBlur(radius=2).image(flat, rng()), flat)
    blurred = C.ImageBlur(radius=1.5).image(img, rng())
    assert blurred.shape == img.shape
    row = blurred[4, :, 0].astype(int)
    assert row[0] < row[4] < row[5] < row[9] and 0 < row[4] < 200  # the edge is smeared
    assert np.array_equal(C.ImageNoise(5.0).image(img, rng(3)), C.ImageNoise(5.0).image(img, rng(3)))


def test_cloud_missing_dropout_noise(grid):
    assert C.CloudMissing().cloud(grid, rng()) is None
    kept = C.PointDropout(rate=0.25).cloud(grid, rng())
    assert kept.shape[0] == round(len(grid) * 0.75)
    as_rows = {tuple(r) for r in grid}
    assert all(tuple(r) in as_rows for r in kept) and len({tuple(r) for r in kept}) == kept.shape[0]
    with pytest.raises(ValueError, match="point_dropout"):
        C.PointDropout(rate=1.0)
    noisy = C.PointNoise(sigma=0.01).cloud(grid, rng())
    d = noisy - grid
    assert np.abs(noisy).max() <= 1.0 and 0.005 < d[np.abs(grid).max(axis=1) < 0.9].std() < 0.015


def test_occluding_block_removes_a_square_over_the_full_height(grid):
    out = C.OccludingBlock(area=0.25).cloud(grid, rng(1))
    out_rows = {tuple(r) for r in out}
    removed = np.array([r for r in grid if tuple(r) not in out_rows])
    # a square of side sqrt(0.25) * 2 = 1.0 in x and y: about a quarter of the points (grid quantisation)
    assert 0.15 < len(removed) / len(grid) < 0.35
    assert np.ptp(removed[:, 0]) <= 1.0 + 1e-9 and np.ptp(removed[:, 1]) <= 1.0 + 1e-9
    # full height: every removed (x, y) is removed at both z levels
    xy = {(round(x, 6), round(y, 6)) for x, y, _ in removed}
    assert len(removed) == 2 * len(xy)
    # no kept point lies inside the removed square
    lo, hi = removed[:, :2].min(axis=0), removed[:, :2].max(axis=0)
    assert not np.any(np.all((out[:, :2] >= lo) & (out[:, :2] <= hi), axis=1))


@pytest.mark.parametrize(
    "name,has_cloud,has_image,expect",
    [
        ("fused", True, True, "fused"),
        ("fused", True, False, "cloud"),
        ("fused", False, True, "image"),
        ("fused", False, False, None),
        ("cloud", False, True, None),
        ("image", True, True, "image"),
    ],
)
def test_fallback_rule(name, has_cloud, has_image, expect):
    assert fallback_descriptor(name, has_cloud, has_image, {"fused", "cloud", "image"}) == expect


def _layout():
    r = np.random.default_rng(4)
    runs = np.repeat(np.arange(3), 30)
    pos = np.c_[np.tile(np.arange(30) * 15.0, 3) + r.normal(0, 2, 90), r.normal(0, 2, 90)]
    return EvalLayout.from_positions(runs, pos, np.tile(np.arange(30) % 2 == 0, 3), radius=25.0)


def test_fallback_equals_the_single_modality_result_exactly():
    layout = _layout()
    r = np.random.default_rng(0)
    clean = {
        "fused": r.normal(size=(len(layout), 16)),
        "cloud": r.normal(size=(len(layout), 8)),
        "image": r.normal(size=(len(layout), 8)),
    }
    q = np.flatnonzero(layout.is_query)
    # image missing: the queries' image descriptors are garbage, their cloud ones unchanged
    corrupted = {"fused": r.normal(size=(q.size, 16)), "cloud": clean["cloud"][q], "image": r.normal(size=(q.size, 8))}
    res = evaluate_corrupted(layout, clean, corrupted, np.ones(q.size, bool), np.zeros(q.size, bool))
    assert res["fused"].used == "cloud"
    assert res["fused"].result.to_dict() == evaluate(layout, clean["cloud"]).to_dict()
    assert res["image"].result is None and res["cloud"].used == "cloud"
    # cloud missing -> the image answers
    corrupted = {"fused": r.normal(size=(q.size, 16)), "cloud": r.normal(size=(q.size, 8)), "image": clean["image"][q]}
    res = evaluate_corrupted(layout, clean, corrupted, np.zeros(q.size, bool), np.ones(q.size, bool))
    assert res["fused"].used == "image" and res["fused"].result.to_dict() == evaluate(layout, clean["image"]).to_dict()
    with pytest.raises(ValueError, match="some queries"):
        evaluate_corrupted(layout, clean, corrupted, np.r_[True, np.zeros(q.size - 1, bool)], np.ones(q.size, bool))
