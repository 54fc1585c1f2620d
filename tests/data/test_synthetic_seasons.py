"""The seasons variant of the synthetic town (``data=synthetic_seasons``, paper Tab. VII) and the standard town's
fingerprint: adding the variant changed none of the standard town's bytes (committed results depend on them)."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import hydra
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from minklocpp.data.benchmark import PNVBenchmark
from minklocpp.data.conditions import POSES_CSV, read_poses_csv
from minklocpp.data.formats import Locations, read_locations_csv, write_cloud_bin, write_image, write_locations_csv
from minklocpp.data.preprocess import SubmapPreprocessor
from minklocpp.data.synthetic import (
    EVAL_CSV,
    EVAL_FOLDER,
    MANIFEST,
    TRAIN_CSV,
    CameraConfig,
    LidarConfig,
    SyntheticTownGenerator,
    TownConfig,
)
from minklocpp.evaluation.conditions import heading_error_deg

from test_synthetic import digest
from tinydata import CONF, REPO

N0, E0 = 5734850.0, 619700.0
sha = lambda b: hashlib.sha256(b).hexdigest()  # noqa: E731

# The standard town as committed (data/synthetic, generated before the seasons variant existed): the identity its
# manifest records, the prepared test set and training tuples, and sample camera frames and submaps.
STANDARD_IDENTITY = "84bbacd96c3d11e6b20b02ee23b8ae192c4b61651829aeadb4bdfe006399ca81"
STANDARD_PREPARED = {
    "oxford_evaluation_database.pickle": "f6a325ecc6b8646688f61e51b7a9b80db07a71b706f0f337a389071ed4edb1ea",
    "oxford_evaluation_query.pickle": "d88d781a3c28af6d7f13abbfc05d25e9fb7beee85b4f89d9f669e6e0ad044977",
    "training_queries_baseline.pickle": "014dafee6d5e86b11219b72b023524aa18b97ed761e6c3f82ba1e3f4efdf5dd6",
    "val_queries_baseline.pickle": "96be908c146b8871be7888a33fdc72149ff30f0e94fd570f0da98fc8900a3421",
}
STANDARD_IMAGES = {  # (run, frame) -> sha256 of the PNG: day, night, rain, snow
    (0, 500): "4279a3662efc53ee9a9a24d37fc7730335d999199b36419c1cf7ce76c0efbf0a",
    (2, 101): "db948ee29258531df8bf33f5f8b475bfb6ee17367481610ebb3fb2bcdaa0c602",
    (3, 700): "06f7913ea6c3aaec697b1297f6ddb3c3c9da507e27f6654a943b263af45cf36b",
    (4, 40): "f955b409b54afe13184eaecce0d8865edfe9a88fa5448279c3f383387670c4f7",
}
STANDARD_CLOUDS = {  # (run, 0 training / 1 evaluation, index) -> sha256 of the .bin
    (3, 1, 60): "37ca895a84e5c52f415a14876abb38cf136ea0c6193f585563bc2c8150442d34",
    (2, 1, 10): "889414a69c0abeef794c44dfa08be1aaea95822d71d5f4a1cc02a60e4862a1be",
    (4, 0, 100): "ff07fac75ada5db3629e231ad0f99ff2b48a28dfd18b6bff2f4874ed9dc6ad20",
    (1, 0, 7): "07b145e0621be1c32274244b0b324b160e5976b6173befe4076e4795a97d2c98",
}


def composed_generator(data: str) -> SyntheticTownGenerator:
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("prepare", overrides=[f"data={data}"])
    return hydra.utils.instantiate(OmegaConf.to_container(cfg.data.generator, resolve=True), _convert_="all")


@pytest.fixture(scope="module")
def standard() -> SyntheticTownGenerator:
    return composed_generator("synthetic")


def test_standard_town_identity_is_unchanged(standard):
    """The manifest identity of data=synthetic: an existing standard town is recognised, never regenerated."""
    assert sha(json.dumps(standard.config_dict(), sort_keys=True).encode()) == STANDARD_IDENTITY
    for key in ("reference_spacing_m", "reference_run", "write_poses"):
        assert key not in standard.config_dict()


def test_standard_town_test_set_is_unchanged(standard, tmp_path):
    """The prepared test set and tuples, rebuilt from the plan's locations alone, are the committed bytes."""
    for p in standard.plan():
        run = tmp_path / "oxford" / p.name
        write_locations_csv(run / TRAIN_CSV, Locations(p.train_ts, p.train_pos[:, 0], p.train_pos[:, 1]))
        write_locations_csv(run / EVAL_CSV, Locations(p.eval_ts, p.eval_pos[:, 0], p.eval_pos[:, 1]))
    regions = standard.regions()
    outputs = (
        PNVBenchmark(root=str(tmp_path), test_regions=regions["test_regions"], val_regions=regions["val_regions"])
        .build()
        .outputs
    )
    got = {Path(k).name: sha(v) for k, v in outputs.items()}
    assert {k: got[k] for k in STANDARD_PREPARED} == STANDARD_PREPARED


def test_standard_town_frames_and_submaps_are_unchanged(standard, tmp_path):
    """Sample frames (day, night, rain, snow) and submaps, rendered and scanned again, are the committed bytes."""
    plans = standard.plan()
    for (run, frame), expected in STANDARD_IMAGES.items():
        write_image(tmp_path / "x.png", standard.render_image(run, frame))
        assert sha((tmp_path / "x.png").read_bytes()) == expected, (run, frame)
    pre = SubmapPreprocessor(
        num_points=standard.num_points, ground_removal=True, ground_height=standard.ground_height_m
    )
    for (run, which, j), expected in STANDARD_CLOUDS.items():
        s = (plans[run].train_s if which == 0 else plans[run].eval_s)[j]
        write_cloud_bin(
            tmp_path / "x.bin",
            pre(standard.raw_submap(run, s), np.random.default_rng([standard.seed, 7, run, which, j])),
        )
        assert sha((tmp_path / "x.bin").read_bytes()) == expected, (run, which, j)


@pytest.mark.skipif(not (REPO / "data" / "synthetic" / MANIFEST).is_file(), reason="no standard town generated here")
def test_the_standard_town_on_disk_is_still_complete(standard):
    root = REPO / "data" / "synthetic"
    assert standard.is_complete(root, root / "images4lidar")


def test_seasons_config_is_the_standard_town_driven_nine_times(standard):
    seasons = composed_generator("synthetic_seasons")
    assert seasons.conditions == [
        "overcast",
        "dawn",
        "dusk",
        "overcast",
        "rain",
        "snow",
        "day",
        "night_headlights",
        "night_rain",
    ]
    assert seasons.reference_run == 0 and seasons.reference_spacing_m == 2.0 and seasons.write_poses
    assert (seasons.seed, seasons.town, seasons.regions()) == (standard.seed, standard.town, standard.regions())
    plans = seasons.plan()
    assert np.allclose(np.diff(plans[0].eval_s), 2.0) and all(np.allclose(np.diff(p.eval_s), 20.0) for p in plans[1:])
    # the traversals drive the standard town's trajectories (same index, same start, lane and GPS error)
    for a, b in zip(plans[:5], standard.plan()):
        assert np.array_equal(a.trajectory.xy, b.trajectory.xy)


# --------------------------------------------------------------------------- the variant on a small town


def tiny(**overrides) -> SyntheticTownGenerator:
    """The few-second town of test_synthetic.py: a 0.6 km loop, sparse LiDAR, 24 x 32 images at 1 Hz."""
    cfg = dict(
        seed=7,
        conditions=["overcast", "night_rain", "day"],
        num_points=1024,
        workers=0,
        test_regions=[[N0 + 150.0, E0 + 20.0, 40.0]],
        val_regions=[[N0 + 10.0, E0 + 170.0, 30.0]],
        town=TownConfig(block_widths_m=[90.0, 80.0], block_heights_m=[80.0, 70.0], route_map=["#.", "##"]),
        lidar=LidarConfig(scan_spacing_m=0.6, beams_per_side=24),
        camera=CameraConfig(image_size=(24, 32), frame_rate_hz=1.0),
    )
    cfg.update(overrides)
    return SyntheticTownGenerator(**cfg)


@pytest.fixture(scope="module")
def towns(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("seasons")
    gens = {"plain": tiny(), "seasons": tiny(reference_spacing_m=3.0, reference_run=0, write_poses=True)}
    for name, gen in gens.items():
        gen.generate(out / name, out / name / "images", progress=False)
    return {name: (gen, out / name) for name, gen in gens.items()}


def test_seasons_keys_at_their_defaults_leave_the_identity_alone():
    assert tiny(reference_spacing_m=None, reference_run=2, write_poses=False).config_dict() == tiny().config_dict()
    assert tiny(reference_spacing_m=3.0).config_dict() != tiny().config_dict()
    with pytest.raises(ValueError, match="reference_spacing_m must be > 0"):
        tiny(reference_spacing_m=0.0)
    with pytest.raises(ValueError, match="reference_run must index one of the 3 conditions"):
        tiny(reference_spacing_m=2.0, reference_run=3)


def test_dense_reference_and_true_poses(towns):
    gen, root = towns["seasons"]
    manifest = json.loads((root / MANIFEST).read_text())["summary"]["runs"]
    assert [r.get("reference", False) for r in manifest] == [True, False, False]
    plans = gen.plan()
    for i, p in enumerate(plans):
        run = root / "oxford" / p.name
        loc = read_locations_csv(run / EVAL_CSV)
        poses = read_poses_csv(run / POSES_CSV)
        assert np.array_equal(poses.timestamps, loc.timestamps)
        assert len(list((run / EVAL_FOLDER).glob("*.bin"))) == len(loc)
        assert np.allclose(np.diff(p.eval_s), 3.0 if i == 0 else gen.eval_spacing_m)
        xy, heading = p.trajectory.pose(p.eval_s)
        assert np.allclose(poses.northing - N0, xy[:, 1]) and np.allclose(poses.easting - E0, xy[:, 0])
        assert np.all(heading_error_deg(poses.heading, heading) < 1e-9)
        # the recorded positions carry the GPS error, the true poses do not
        err = np.hypot(loc.northing - poses.northing, loc.easting - poses.easting)
        assert 0.0 < err.mean() < 4.0
        # the heading is the direction of travel between neighbouring true positions (straight stretches)
        d = np.diff(np.stack([poses.northing, poses.easting], axis=1), axis=0)
        travel = np.arctan2(d[:, 0], d[:, 1])
        straight = heading_error_deg(poses.heading[1:], poses.heading[:-1]) < 0.5
        assert np.median(heading_error_deg(travel[straight], poses.heading[1:][straight])) < 2.0


def test_the_reference_changes_no_other_traversal(towns):
    """The dense reference adds files to its own run only: every other file is the plain config's byte for byte."""
    (_, plain), (gen, seasons) = towns["plain"], towns["seasons"]
    a, b = digest(plain), digest(seasons)
    ref = gen.plan()[0].name
    assert {k: v for k, v in a.items() if ref not in k} == {
        k: v for k, v in b.items() if ref not in k and not k.endswith(POSES_CSV)
    }
    assert {k for k in b if k.endswith(POSES_CSV)} == {f"oxford/{p.name}/{POSES_CSV}" for p in gen.plan()}
    for k in a:  # the reference's training submaps and images are the same; its evaluation folder is denser
        if ref in k and EVAL_FOLDER + "/" not in k and not k.endswith(EVAL_CSV):
            assert a[k] == b[k], k


def test_night_headlights_light_the_near_field_and_leave_the_far_field_dark():
    """Measured on frames of the default town (conditions_informative.py): the standard night is lit far more than
    near (lamp pools, lit windows); the seasons night the other way round, as a car's low beam does."""
    gen = SyntheticTownGenerator(workers=0)
    frames = [300, 600, 900, 1200]

    def bands(cond: str) -> tuple[float, float]:
        lum = np.stack([gen.render_image(1, k, cond) for k in frames]).astype(float).mean(-1) / 255
        h = lum.shape[1]
        hz = int(gen.camera.horizon * h)
        return lum[:, 3 * h // 4 :].mean(), lum[:, hz - 12 : hz].mean()

    near, far = bands("night")
    assert near < far
    near_h, far_h = bands("night_headlights")
    assert near_h > 2 * far_h and near_h > near and far_h < far
    near_r, far_r = bands("night_rain")
    assert near_r > far_r


def test_night_rain_scans_like_rain(towns):
    gen, _ = towns["seasons"]
    h = gen.lidar.sensor_height_m
    for s in gen.plan()[1].eval_s[::6]:
        dry, wet, rain = (
            gen.raw_submap(1, s, "night_headlights"),
            gen.raw_submap(1, s, "night_rain"),
            gen.raw_submap(1, s, "rain"),
        )
        near = lambda p: int((np.hypot(p[:, 1], p[:, 2] - h) < 1.5).sum())  # noqa: E731
        assert near(dry) == 0 and near(wet) >= 5 and len(wet) < len(dry)
        assert np.array_equal(wet, rain)  # the same weather returns: only the camera differs
