"""The synthetic multimodal benchmark generator: layout, formats, determinism and the physics that
make it a fair stand-in (places match across runs, ground removed, conditions, image shortcut)."""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from minklocpp.data.formats import read_cloud_bin, read_image, read_locations_csv
from minklocpp.data.preprocess import SubmapPreprocessor, fit_ground_plane
from minklocpp.data.synthetic.generator import MURALS_VERSION, _identity
from minklocpp.data.synthetic import (
    CONDITIONS,
    DEFAULT_TEST_REGIONS,
    DEFAULT_VAL_REGIONS,
    EVAL_CSV,
    EVAL_FOLDER,
    MANIFEST,
    TRAIN_CSV,
    TRAIN_FOLDER,
    CameraConfig,
    LidarConfig,
    SyntheticTownGenerator,
    TownConfig,
    in_boxes,
)

N0, E0 = 5734850.0, 619700.0  # default town origin (UTM)
# an L-shaped 0.6 km loop: test box on its north-west end, validation box on its south-east corner
TEST_BOX = [N0 + 150.0, E0 + 20.0, 40.0]
VAL_BOX = [N0 + 10.0, E0 + 170.0, 30.0]


def tiny(**overrides) -> SyntheticTownGenerator:
    """A few-second config: 0.6 km loop, 2 runs (day, night), sparse LiDAR, 24x32 images at 1 Hz."""
    cfg = dict(
        seed=7,
        conditions=["day", "night"],
        num_points=1024,
        workers=0,
        test_regions=[TEST_BOX],
        val_regions=[VAL_BOX],
        town=TownConfig(block_widths_m=[90.0, 80.0], block_heights_m=[80.0, 70.0], route_map=["#.", "##"]),
        lidar=LidarConfig(scan_spacing_m=0.6, beams_per_side=24),
        camera=CameraConfig(image_size=(24, 32), frame_rate_hz=1.0),
    )
    cfg.update(overrides)
    return SyntheticTownGenerator(**cfg)


def digest(folder: Path) -> dict[str, str]:
    """Relative path -> sha1 of every data file (manifest excluded: it records paths and seconds)."""
    return {
        str(p.relative_to(folder)): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != MANIFEST
    }


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> tuple[SyntheticTownGenerator, Path, Path, dict]:
    gen = tiny()
    out = tmp_path_factory.mktemp("synthetic")
    summary = gen.generate(out / "benchmark", out / "images", progress=False)
    return gen, out / "benchmark", out / "images", summary


def test_layout_and_formats(dataset):
    gen, root, images, summary = dataset
    runs = sorted(p.name for p in (root / "oxford").iterdir())
    assert len(runs) == 2 and runs == [r["name"] for r in summary["runs"]]
    assert all(re.fullmatch(r"\d{4}-\d{2}-\d{2}-\d{2}-\d{2}-\d{2}", r) for r in runs)
    assert len({r[:10] for r in runs}) == len(runs)  # distinct dates
    all_ts: list[int] = []
    for run in runs:
        for folder, csv in ((TRAIN_FOLDER, TRAIN_CSV), (EVAL_FOLDER, EVAL_CSV)):
            text = (root / "oxford" / run / csv).read_text()
            assert text.splitlines()[0] == "timestamp,northing,easting"
            loc = read_locations_csv(root / "oxford" / run / csv)
            bins = sorted((root / "oxford" / run / folder).iterdir())
            assert {int(p.stem) for p in bins} == set(loc.timestamps.tolist())
            assert all(p.stat().st_size == gen.num_points * 3 * 8 for p in bins)
            assert np.all(np.abs(loc.northing - N0 - 75) < 200) and np.all(np.abs(loc.easting - E0 - 85) < 200)
            all_ts += loc.timestamps.tolist()
        pngs = sorted((images / run).iterdir())
        assert len(pngs) == summary["runs"][runs.index(run)]["images"] > 0
        for p in pngs[::10]:
            assert read_image(p, expected_size=gen.camera.image_size).shape == (24, 32, 3)
        all_ts += [int(p.stem) for p in pngs]
    assert all(len(str(t)) == 16 for t in all_ts)
    assert len(all_ts) == len(set(all_ts)), "timestamps must be unique across clouds and images"
    assert not list((root / "oxford").rglob("*.pickle")) and not list(images.rglob("*.pickle"))


def test_submaps_are_spaced_like_pointnetvlad(dataset):
    gen, root, _, _ = dataset
    run = sorted((root / "oxford").iterdir())[0]
    for csv, spacing in ((TRAIN_CSV, gen.train_spacing_m), (EVAL_CSV, gen.eval_spacing_m)):
        pos = read_locations_csv(run / csv).positions
        step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        assert abs(np.median(step) - spacing) < 0.25 * spacing  # GPS noise and corner cuts blur the spacing


def test_camera_frames_interleave_with_submaps(dataset):
    gen, root, images, _ = dataset
    for run in sorted((root / "oxford").iterdir()):
        cam = np.sort([int(p.stem) for p in (images / run.name).iterdir()])
        lidar = read_locations_csv(run / TRAIN_CSV).timestamps
        near = np.abs(cam[None, :] - lidar[:, None]) <= 1_000_000
        # a frame every 1 / frame_rate seconds: every submap has frames within +-1 s
        assert near.sum(axis=1).min() >= int(2 * gen.camera.frame_rate_hz) - 1
        assert cam.min() < lidar.min() and cam.max() > lidar.max() - 1e6 / gen.camera.frame_rate_hz


def test_clouds_are_normalised_and_ground_free(dataset):
    gen, root, _, _ = dataset
    run = sorted((root / "oxford").iterdir())[0]
    files = sorted((run / TRAIN_FOLDER).iterdir())
    clouds = [read_cloud_bin(p, num_points=gen.num_points) for p in files]
    assert all(c.dtype == np.float64 and np.abs(c).max() <= 1.0 for c in clouds)
    radius = [np.linalg.norm(c - c.mean(0), axis=1).mean() for c in clouds]
    assert abs(np.median(radius) - 0.5) < 0.03  # PNV scaling (mean radius 0.5); clipping to [-1, 1] shrinks a few

    def plane_fraction(c: np.ndarray) -> float:
        """Share of points on the best near-horizontal plane among the lowest points (z up again)."""
        up = c * np.array([1.0, 1.0, -1.0])  # PNV negates the coordinates
        n, d = fit_ground_plane(up, np.random.default_rng(0), inlier_dist=0.005, iterations=200)
        return float(np.mean(np.abs(up @ n + d) <= 0.005))

    plan = gen.plan()[0]
    written = [plane_fraction(c) for c in clouds[::6]]
    with_ground = [
        plane_fraction(
            SubmapPreprocessor(num_points=gen.num_points, ground_removal=False)(
                gen.raw_submap(0, s), np.random.default_rng(0)
            )
        )
        for s in plan.train_s[::6]
    ]
    assert np.median(written) < 0.15
    assert np.median(with_ground) > 1.8 * np.median(written)


def test_same_seed_same_bytes_any_workers_and_different_seed_differs(dataset, tmp_path):
    gen, root, images, _ = dataset
    again = tiny(workers=2)
    again.generate(tmp_path / "a" / "benchmark", tmp_path / "a" / "images", progress=False)
    assert digest(tmp_path / "a" / "benchmark") == digest(root)
    assert digest(tmp_path / "a" / "images") == digest(images)
    other = tiny(seed=8, conditions=["day"])
    other.generate(tmp_path / "b" / "benchmark", tmp_path / "b" / "images", progress=False)
    new, old = digest(tmp_path / "b" / "benchmark"), digest(root)
    assert set(new).isdisjoint(old)  # other run names and timestamps
    c_new = [
        read_cloud_bin(tmp_path / "b" / "benchmark" / k, num_points=1024) for k in sorted(new) if k.endswith(".bin")
    ][:20]
    c_old = [read_cloud_bin(root / k, num_points=1024) for k in sorted(old) if k.endswith(".bin")][:20]
    assert not any(np.array_equal(a, b) for a, b in zip(c_new, c_old))


def chamfer(a: np.ndarray, b: np.ndarray) -> float:
    return float(cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean())


def test_places_match_across_traversals(dataset):
    gen, root, _, _ = dataset
    day, night = sorted((root / "oxford").iterdir())
    ld, ln = read_locations_csv(day / TRAIN_CSV), read_locations_csv(night / TRAIN_CSV)
    wins = 0
    picks = range(0, len(ld), 5)
    for i in picks:
        d = np.linalg.norm(ln.positions - ld.positions[i], axis=1)
        same, far = int(np.argmin(d)), int(np.argmin(np.where(d > 100.0, d, np.inf)))
        a = read_cloud_bin(day / TRAIN_FOLDER / f"{ld.timestamps[i]}.bin", num_points=None)
        same_d = chamfer(a, read_cloud_bin(night / TRAIN_FOLDER / f"{ln.timestamps[same]}.bin", num_points=None))
        far_d = chamfer(a, read_cloud_bin(night / TRAIN_FOLDER / f"{ln.timestamps[far]}.bin", num_points=None))
        wins += same_d < far_d
    assert wins >= 0.9 * len(picks)


def test_night_is_darker_than_day_and_rain_changes_the_image(dataset):
    gen, _, _, _ = dataset
    frames = range(0, gen.plan()[0].image_s.size, 8)
    day = np.array([gen.render_image(0, k, "day").mean() for k in frames])
    night = np.array([gen.render_image(0, k, "night").mean() for k in frames])
    rain = np.array([gen.render_image(0, k, "rain").astype(float) for k in frames])
    assert np.all(night < 0.5 * day)
    assert rain.mean() < day.mean()
    assert all(
        not np.array_equal(gen.render_image(0, k, c), gen.render_image(0, k, "day"))
        for c in CONDITIONS
        if c != "day"
        for k in (0, 5)
    )


def test_rain_drops_returns_and_adds_spurious_near_ones(dataset):
    gen, _, _, _ = dataset
    for s in gen.plan()[0].train_s[::15]:
        dry, wet = gen.raw_submap(0, s, "day"), gen.raw_submap(0, s, "rain")
        # distance to the sensor's path (y = 0, z = sensor height) in the submap frame
        near = lambda p: int((np.hypot(p[:, 1], p[:, 2] - gen.lidar.sensor_height_m) < 1.5).sum())  # noqa: E731
        far = lambda p: int((np.hypot(p[:, 1], p[:, 2] - gen.lidar.sensor_height_m) > 3.0).sum())  # noqa: E731
        assert near(dry) == 0 and near(wet) >= 5
        assert far(wet) < 0.93 * far(dry)


def test_image_shortcut_only_in_training_area(dataset, tmp_path):
    gen, root, images, _ = dataset
    on = tiny(image_shortcut=True)
    on.generate(tmp_path / "benchmark", tmp_path / "images", progress=False)
    assert digest(tmp_path / "benchmark") == digest(root), "murals have no geometry: LiDAR must be unchanged"
    # no frame taken inside a held-out box, or within the margin of one, may show a mural
    near_held_out = [[n, e, h + on.shortcut_margin_m] for n, e, h in gen.test_regions + gen.val_regions]
    changed_train, n_train, changed_held = 0, 0, 0
    night_gain = []
    for r, plan in enumerate(gen.plan()):
        pos = plan.trajectory.recorded(plan.image_s)  # (x, y) local; use the true pose for the box test
        xy, _ = plan.trajectory.pose(plan.image_s)
        inside = in_boxes(xy[:, 1] + N0, xy[:, 0] + E0, near_held_out)
        for k, ts in enumerate(plan.image_ts):
            a = read_image(images / plan.name / f"{ts}.png").astype(int)
            b = read_image(tmp_path / "images" / plan.name / f"{ts}.png").astype(int)
            diff = np.abs(a - b).max(axis=2) > 0
            if inside[k]:
                changed_held += int(diff.any())
            else:
                n_train += 1
                changed_train += int(diff.sum() > 4)
                if plan.condition == "night" and diff.sum() > 4:
                    night_gain.append(b[diff].mean() - a[diff].mean())
        assert pos.shape == xy.shape
    assert changed_held == 0, "a mural is visible from a camera inside or near a test or validation box"
    assert changed_train > 0.5 * n_train, f"murals in only {changed_train} of {n_train} training-area frames"
    assert np.mean(night_gain) > 40, "murals must stay bright at night"


def test_mural_code_is_smooth_and_place_specific():
    from minklocpp.data.synthetic.generator import _centreline, _config_key, _town

    gen = tiny(image_shortcut=True)
    murals = _town(_config_key(gen))[1]
    assert murals.on.any()
    s = np.arange(0.0, 600.0, 5.0)
    c = murals.colour(s, np.zeros_like(s))
    near = np.linalg.norm(c[2:] - c[:-2], axis=1)  # 10 m apart
    far = np.linalg.norm(c[20:] - c[:-20], axis=1)  # 100 m apart
    assert near.max() < 0.25 and np.median(far) > 2 * near.max()
    off = _town(_config_key(tiny()))[1]
    assert not off.on.any()
    assert _centreline(_config_key(gen))[0].shape[1] == 2


def test_dataset_identity_ignores_what_does_not_change_the_output_and_dates_the_murals(dataset, tmp_path):
    gen, root, images, _ = dataset
    assert tiny(shortcut_margin_m=99.0, workers=2).is_complete(root, images), "shortcut off: its margin changes nothing"
    assert not tiny(image_shortcut=True).is_complete(root, images)
    on = tiny(image_shortcut=True)
    assert on.config_dict()["murals_version"] == MURALS_VERSION
    # a shortcut dataset painted by an older mural layout (manifest without the version) is not reused
    manifest = json.loads((root / MANIFEST).read_text())
    manifest["config"] = {k: v for k, v in on.config_dict().items() if k != "murals_version"}
    (tmp_path / MANIFEST).write_text(json.dumps(manifest))
    assert not on.is_complete(tmp_path)
    manifest["config"] = on.config_dict()
    (tmp_path / MANIFEST).write_text(json.dumps(manifest))
    assert _identity(manifest["config"]) == on.config_dict()


def test_reuses_a_complete_dataset_and_refuses_another_config(dataset, tmp_path):
    gen, root, images, summary = dataset
    again = tiny().generate(root, images, progress=False)
    assert again["reused"] and again["training_submaps"] == summary["training_submaps"]
    assert tiny().is_complete(root) and tiny().is_complete(root, images)
    assert not tiny(seed=9).is_complete(root) and not tiny().is_complete(tmp_path)
    with pytest.raises(FileExistsError):
        tiny(seed=9).generate(root, images, progress=False)
    # an interrupted generation (no manifest) is redone and stray files are removed
    small = tiny(conditions=["day"], camera=CameraConfig(image_size=(12, 16), frame_rate_hz=0.5))
    small.generate(tmp_path / "b", tmp_path / "i", progress=False)
    stray = next((tmp_path / "b" / "oxford").iterdir()) / TRAIN_FOLDER / "1000000000000000.bin"
    stray.write_bytes(b"")
    (tmp_path / "b" / MANIFEST).unlink()
    redo = small.generate(tmp_path / "b", tmp_path / "i", progress=False)
    assert not redo["reused"] and not stray.exists() and (tmp_path / "b" / MANIFEST).exists()
    # overwrite replaces the old runs instead of mixing them with the new ones
    other = tiny(seed=9, conditions=["day"], camera=small.camera).generate(
        tmp_path / "b", tmp_path / "i", progress=False, overwrite=True
    )
    assert sorted(p.name for p in (tmp_path / "b" / "oxford").iterdir()) == [r["name"] for r in other["runs"]]
    assert sorted(p.name for p in (tmp_path / "i").iterdir()) == [r["name"] for r in other["runs"]]


def test_default_regions_split_the_route_like_pointnetvlad():
    gen = SyntheticTownGenerator()
    assert gen.regions() == {"test_regions": DEFAULT_TEST_REGIONS, "val_regions": DEFAULT_VAL_REGIONS}
    plans = gen.plan()
    assert len(plans) >= 5 and len({p.condition for p in plans}) == len(plans)
    p = plans[0]
    assert 300 <= p.train_s.size <= 400 and 150 <= p.eval_s.size <= 200
    n, e = p.train_pos[:, 0], p.train_pos[:, 1]
    test, val = in_boxes(n, e, DEFAULT_TEST_REGIONS), in_boxes(n, e, DEFAULT_VAL_REGIONS)
    assert 0.20 <= test.mean() <= 0.28 and 0.07 <= val.mean() <= 0.13 and not (test & val).any()


def test_config_from_plain_mappings_like_hydra():
    gen = SyntheticTownGenerator(
        conditions=("day", "rain"),
        camera={"image_size": [24, 32], "frame_rate_hz": 2.0},
        town={"block_widths_m": [90, 80], "block_heights_m": [80, 70], "route_map": ["#.", "##"]},
    )
    assert isinstance(gen.camera, CameraConfig) and gen.camera.image_size == (24, 32)
    assert isinstance(gen.town, TownConfig) and gen.conditions == ["day", "rain"]
    with pytest.raises(ValueError, match="unknown conditions"):
        SyntheticTownGenerator(conditions=["fog"])
    with pytest.raises(ValueError, match="single loop|touches itself"):
        SyntheticTownGenerator(
            town={"block_widths_m": [90, 80], "block_heights_m": [80, 70], "route_map": ["#.", ".#"]}
        ).plan()
