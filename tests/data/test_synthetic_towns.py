"""The unseen towns (``data=synthetic_campus`` / ``_residential`` / ``_business``) and the reverse traversals
(``data=synthetic_reverse``) of issue 31: their configs lay out valid evaluation sets, the character knobs do what
they say, and none of it changes the standard town (its identity and bytes: test_synthetic_seasons.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from minklocpp.data.benchmark import PNVBenchmark
from minklocpp.data.conditions import POSES_CSV, PoseFiles, write_poses_csv
from minklocpp.data.formats import Locations, write_locations_csv
from minklocpp.data.layout import EvalLayout
from minklocpp.data.synthetic import EVAL_CSV, TRAIN_CSV, SyntheticTownGenerator, TownConfig
from minklocpp.data.synthetic.town import CROWN, FENCE, HEDGE, TRUNK, WALL, Town
from minklocpp.evaluation.conditions import heading_error_deg
from minklocpp.evaluation.directions import DirectionSplit

from test_synthetic_seasons import composed_generator, tiny

TOWNS = ("synthetic_campus", "synthetic_residential", "synthetic_business")


def prepared_from_plan(gen: SyntheticTownGenerator, root: Path) -> dict:
    """The prepared evaluation sets of ``gen``, built from its plan's locations alone (no geometry): name -> bytes."""
    for p in gen.plan():
        run = root / "oxford" / p.name
        write_locations_csv(run / TRAIN_CSV, Locations(p.train_ts, p.train_pos[:, 0], p.train_pos[:, 1]))
        write_locations_csv(run / EVAL_CSV, Locations(p.eval_ts, p.eval_pos[:, 0], p.eval_pos[:, 1]))
        if gen.write_poses:
            write_poses_csv(run / POSES_CSV, gen._true_poses(p))
    regions = gen.regions()
    build = PNVBenchmark(
        root=str(root), test_regions=regions["test_regions"], val_regions=regions["val_regions"]
    ).build()
    return build


@pytest.fixture(scope="module")
def towns() -> dict[str, SyntheticTownGenerator]:
    return {name: composed_generator(name) for name in ("synthetic", *TOWNS)}


@pytest.mark.parametrize("name", TOWNS)
def test_each_town_keeps_the_standard_sensors_and_conditions_and_lays_out_its_sets(towns, name, tmp_path):
    gen, std = towns[name], towns["synthetic"]
    assert (gen.conditions, gen.lidar, gen.camera, gen.num_points, gen.trajectory) == (
        std.conditions,
        std.lidar,
        std.camera,
        std.num_points,
        std.trajectory,
    )
    assert gen.town != std.town and gen.seed != std.seed and gen.reverse_runs == []
    summary = prepared_from_plan(gen, tmp_path).summary
    length = gen.plan()[0].trajectory.length
    assert 1300.0 < length < 1600.0  # a 1.3-1.6 km loop: its generation stays near a minute of one core
    # about half of each traversal's evaluation submaps are queries; training and validation areas are not empty
    per_run = length / gen.eval_spacing_m
    assert 0.35 * per_run * 5 < summary["test_queries"] < 0.6 * per_run * 5
    assert summary["test_queries_with_positives"] == summary["test_queries"]
    assert summary["train_tuples"] > 50 and summary["val_tuples"] > 10


def _heights_and_kinds(cfg: TownConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    town = Town.build(cfg, np.random.default_rng(0))
    S = town.prims.num_segments
    facade = town.materials.kind[:S] == 0
    widths = np.linalg.norm(town.prims.seg_b - town.prims.seg_a, axis=1)[facade]
    return town.prims.seg_z[:S][facade, 1], widths, town.materials.kind


def test_the_towns_have_their_character(towns):
    """Campus: wide buildings; residential: low small houses, hedges and trees; business: tall blocks."""
    std_h, std_w, std_k = _heights_and_kinds(towns["synthetic"].town)
    campus_h, campus_w, _ = _heights_and_kinds(towns["synthetic_campus"].town)
    res_h, res_w, res_k = _heights_and_kinds(towns["synthetic_residential"].town)
    bus_h, _, bus_k = _heights_and_kinds(towns["synthetic_business"].town)
    assert np.median(campus_w) > 1.5 * np.median(std_w) and np.median(res_w) < np.median(std_w)
    assert res_h.max() < 8.0 < np.median(std_h) * 2 < np.median(bus_h)
    trees = lambda k: int((k == CROWN).sum())  # noqa: E731
    assert trees(res_k) > trees(std_k) > trees(bus_k)
    assert (res_k == HEDGE).sum() > (res_k == WALL).sum() and (bus_k == HEDGE).sum() == 0


def test_character_knobs_at_their_defaults_leave_the_town_and_identity_alone():
    base = tiny()
    same = tiny(
        town=TownConfig(
            block_widths_m=[90.0, 80.0],
            block_heights_m=[80.0, 70.0],
            route_map=["#.", "##"],
            gap_tree_prob=0.5,
            gap_fill_weights=None,
            tower_floors=(2, 5),
        )
    )
    assert same.config_dict() == base.config_dict() and "gap_tree_prob" not in base.config_dict()["town"]
    a, b = Town.build(base.town, np.random.default_rng(1)), Town.build(same.town, np.random.default_rng(1))
    assert np.array_equal(a.prims.seg_a, b.prims.seg_a) and np.array_equal(a.materials.kind, b.materials.kind)
    hedges = TownConfig(gap_fill_prob=1.0, gap_fill_weights=(0.0, 0.0, 1.0), gap_tree_prob=0.0, tree_side_prob=0.0)
    kinds = Town.build(hedges, np.random.default_rng(1)).materials.kind
    assert (kinds == HEDGE).sum() > 0 and (kinds == WALL).sum() == (kinds == FENCE).sum() == 0
    assert (kinds == TRUNK).sum() == 0 and "gap_fill_weights" in tiny(town=hedges).config_dict()["town"]
    for bad, match in (
        ({"gap_tree_prob": 1.5}, "gap_tree_prob"),
        ({"gap_fill_weights": (0, 0, 0)}, "gap_fill_weights"),
        ({"tower_floors": (5, 2)}, "tower_floors"),
    ):
        with pytest.raises(ValueError, match=match):
            TownConfig(**bad)


def test_reverse_traversals_drive_the_loop_the_other_way(tmp_path):
    """The reverse variant's config, and on the tiny town: the reverse run passes each place at ~180 degrees in the
    other lane, the forward runs are the plain config's, and the direction split finds exactly its pairs reverse."""
    variant = composed_generator("synthetic_reverse")
    assert variant.reverse_runs == [2, 3] and variant.conditions == ["day", "overcast", "day", "overcast"]
    standard = composed_generator("synthetic")
    assert (variant.seed, variant.town, variant.regions()) == (standard.seed, standard.town, standard.regions())
    for a, b in zip(variant.plan()[:2], standard.plan()):
        assert a.name == b.name and np.array_equal(a.trajectory.xy, b.trajectory.xy)
    with pytest.raises(ValueError, match="reverse_runs"):
        tiny(reverse_runs=[3])

    gen = tiny(conditions=["day", "overcast", "day"], reverse_runs=[2], write_poses=True)
    plain = tiny(conditions=["day", "overcast", "day"], write_poses=True)
    assert "reverse_runs" in gen.config_dict() and "reverse_runs" not in plain.config_dict()
    plans, plain_plans = gen.plan(), plain.plan()
    assert all(np.array_equal(p.trajectory.xy, q.trajectory.xy) for p, q in zip(plans[:2], plain_plans[:2]))
    fwd, rev = plans[0].trajectory, plans[2].trajectory
    xy, hd = rev.pose(rev.s[::50])
    near = np.argmin(np.linalg.norm(fwd.xy[None, :, :] - xy[:, None, :], axis=2), axis=1)
    straight = np.abs(np.diff(fwd.heading))[np.minimum(near, len(fwd.heading) - 2)] < 1e-6
    err = heading_error_deg(hd, fwd.heading[near])[straight]
    assert err.size > 10 and np.all(err > 175.0)
    lane = np.linalg.norm(xy - fwd.xy[near], axis=1)[straight]  # the other lane: twice the lane offset apart
    assert 2.5 < np.median(lane) < 7.0

    build = prepared_from_plan(gen, tmp_path)
    files = build.eval_sets["test"]
    layout = EvalLayout.from_pnv(*files)
    res = DirectionSplit(PoseFiles(str(tmp_path)))(
        layout, {"cloud": np.random.default_rng(0).normal(size=(len(layout), 4))}
    )
    per = res["heads"]["cloud"]
    assert per["same"]["num_pairs"] == 2 and per["reverse"]["num_pairs"] == 4  # (0, 1), (1, 0) | every pair with 2
    assert res["counts"]["same"] > 0 and res["counts"]["reverse"] > 0
