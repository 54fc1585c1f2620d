"""The dense LiDAR variants (issue 31): the distinct points of a written submap counted (against brute force on the
files), the box's losses refilled from the submap's own returns only when asked (the standard path is the
preprocessor's bytes), and the dense configs are their towns with nothing but the sensor changed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from minklocpp.data.preprocess import SubmapPreprocessor
from minklocpp.data.synthetic import SyntheticTownGenerator, TownConfig
from minklocpp.data.synthetic.generator import EVAL_FOLDER, MANIFEST, TRAIN_FOLDER
from minklocpp.data.synthetic.submaps import count_distinct, density_line, density_summary, make_submap
from test_synthetic_seasons import composed_generator

PRE = SubmapPreprocessor(num_points=1024, ground_removal=True, ground_height=0.25)


def _raw(seed: int = 0, far: int = 300) -> np.ndarray:
    """A flat road (z = 0), a block of returns around the sensor and a far cluster that normalisation pushes out of
    the [-1, 1] box (metres, z up)."""
    rng = np.random.default_rng(seed)
    road = np.c_[rng.uniform(-30, 30, (8000, 2)), rng.normal(0.0, 0.01, 8000)]
    near = np.c_[rng.uniform(-10, 10, (12000, 2)), rng.uniform(0.6, 6.0, 12000)]
    distant = np.c_[rng.uniform(78, 82, (far, 1)), rng.uniform(-2, 2, (far, 1)), rng.uniform(1.0, 5.0, (far, 1))]
    return np.concatenate([road, near, distant])


def test_count_distinct_and_the_summary_against_brute_force():
    cloud = np.array([[0.1, 0.2, 0.3], [0.1, 0.2, 0.3], [0.0, 0.0, 0.0], [0.1, 0.2, 0.31]])
    assert count_distinct(cloud) == len({tuple(p) for p in cloud.tolist()}) == 3
    counts = [4096, 4000, 4096, 1200, 4096, 4096, 3999, 4096, 4096, 4096]
    s = density_summary(counts, 4096)
    assert s["submaps"] == 10 and s["full_fraction"] == sum(c >= 4096 for c in counts) / 10 == 0.7
    assert s["distinct_median"] == float(np.median(counts)) and s["distinct_min"] == 1200
    assert s["distinct_p5"] == pytest.approx(np.percentile(counts, 5))
    assert density_line(s).startswith("70.0 % of 10 submaps hold 4096 distinct non-ground points (median 4096")
    assert density_summary([], 4096) == {"num_points": 4096, "submaps": 0}


def test_the_standard_path_is_the_preprocessor_and_the_dense_one_refills_from_the_box():
    raw = _raw()
    plain = make_submap(PRE, raw, np.random.default_rng(3))
    np.testing.assert_array_equal(plain, PRE(raw, np.random.default_rng(3)))  # the standard town's bytes
    assert count_distinct(plain) < PRE.num_points  # the far cluster left the box: duplicates fill the cloud
    dense = make_submap(PRE, raw, np.random.default_rng(3), distinct=True)
    assert dense.shape == (PRE.num_points, 3) and np.abs(dense).max() <= 1.0
    assert count_distinct(dense) == PRE.num_points
    # mapped back with the first pass's transform, every point lies among the near block's returns (the box of
    # the near block, the road removed as ground), never in the far cluster
    _, centroid, mpu = PRE.with_transform(raw, np.random.default_rng(3))
    metric = centroid - mpu * dense
    assert (metric[:, 0] < 11).all() and (metric[:, 2] > 0.25).all()
    # a submap the first pass fills already is left as it was; the same generator state gives the same cloud
    full = _raw(far=0)
    np.testing.assert_array_equal(
        make_submap(PRE, full, np.random.default_rng(4), distinct=True), PRE(full, np.random.default_rng(4))
    )
    np.testing.assert_array_equal(dense, make_submap(PRE, raw, np.random.default_rng(3), distinct=True))


def test_the_dense_configs_change_the_sensor_and_nothing_else():
    for town in ("synthetic", "synthetic_campus", "synthetic_residential", "synthetic_business"):
        base, dense = composed_generator(town).config_dict(), composed_generator(f"{town}_dense").config_dict()
        assert "distinct_points" not in base and dense.pop("distinct_points") is True
        lidar = dense.pop("lidar")
        changed = {k: v for k, v in lidar.items() if v != base["lidar"][k]}
        assert changed == {"beams_per_side": 192, "scan_spacing_m": 0.1}
        base.pop("lidar")
        assert dense == base, town
    assert SyntheticTownGenerator(distinct_points=False).config_dict() == SyntheticTownGenerator().config_dict()


@pytest.mark.slow
def test_the_generation_counts_the_distinct_points_of_every_file_it_writes(tmp_path, capsys):
    """A tiny town written twice, with and without the refill: the summary's counts are the files' (brute force), the
    refill only adds distinct points, and a submap the preprocessor filled already is the same file."""
    n0, e0 = 5734850.0, 619700.0
    common = dict(
        seed=7,
        conditions=["day"],
        workers=0,
        camera={"image_size": [24, 32]},
        num_points=2048,
        test_regions=[[n0 + 150.0, e0 + 20.0, 40.0]],
        val_regions=[[n0 + 10.0, e0 + 170.0, 30.0]],
        town=TownConfig(block_widths_m=[90.0, 80.0], block_heights_m=[80.0, 70.0], route_map=["#.", "##"]),
    )
    counts, clouds = {}, {}
    for distinct in (False, True):
        root = tmp_path / str(distinct)
        gen = SyntheticTownGenerator(**common, distinct_points=distinct)
        summary = gen.generate(root, root / "images", progress=True)
        files = sorted(root.glob(f"oxford/*/{TRAIN_FOLDER}/*.bin")) + sorted(root.glob(f"oxford/*/{EVAL_FOLDER}/*.bin"))
        clouds[distinct] = [np.fromfile(f, dtype=np.float64).reshape(-1, 3) for f in files]
        counts[distinct] = [len({tuple(p) for p in c.tolist()}) for c in clouds[distinct]]
        assert summary["submap_points"] == density_summary(counts[distinct], 2048)
        assert summary["submap_points"]["submaps"] == summary["training_submaps"] + summary["evaluation_submaps"]
        assert json.loads((root / MANIFEST).read_text())["summary"]["submap_points"] == summary["submap_points"]
        assert "submaps hold 2048 distinct non-ground points" in capsys.readouterr().err
        again = gen.generate(root, root / "images", progress=False)
        assert again["reused"] and again["submap_points"] == summary["submap_points"]
    plain, dense = np.array(counts[False]), np.array(counts[True])
    assert (dense >= plain).all() and (dense > plain).any() and (dense <= 2048).all()
    for a, b, n in zip(clouds[False], clouds[True], plain):
        if n == 2048:
            np.testing.assert_array_equal(a, b)
