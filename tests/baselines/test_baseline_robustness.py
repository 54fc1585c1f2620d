"""Degraded queries for the training-free baselines (``baseline.py eval.corruptions=[...]``): each query's draw is
keyed as eval.py's (seed, submap), the corrupted descriptors are the baselines' descriptors of hand-rotated clouds,
and the recall is the protocol's on the mixed descriptors with the baseline's own ranking (brute force here)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from minklocpp.baselines import BEVGrid, ScanContext
from minklocpp.data.datasets import corruption_rng, element_key
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation import corruptions as C
from minklocpp.tasks.baseline import corrupted_queries, robustness

N_PLACES = 6


def _turn(pts: np.ndarray, deg: float) -> np.ndarray:
    """(N, 3) turned by ``deg`` about z, written out by hand."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.c_[c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1], pts[:, 2]]


def _raw() -> SimpleNamespace:
    """Six places 100 m apart, seen by a database run and a query run (the same clouds, a little noise)."""
    rng = np.random.default_rng(7)
    places = [np.c_[rng.uniform(-0.9, 0.9, (200, 2)), rng.uniform(-0.5, 0.5, (200, 1))] for _ in range(N_PLACES)]
    clouds = places + [p + rng.normal(0, 0.005, p.shape) for p in places]
    runs = np.repeat([0, 1], N_PLACES)
    paths = [f"run{r}/pointcloud_20m/{i:04d}.bin" for r in (0, 1) for i in range(N_PLACES)]
    positions = np.tile(np.c_[np.arange(N_PLACES) * 100.0, np.zeros(N_PLACES)], (2, 1))
    is_query = np.r_[np.zeros(N_PLACES, bool), np.ones(N_PLACES, bool)]
    layout = EvalLayout.from_positions(runs, positions, is_query, radius=10.0, rel_paths=paths)
    return SimpleNamespace(layout=layout, clouds=clouds, images=None)


def test_each_query_draws_its_random_yaw_from_the_seed_and_its_submap():
    raw = _raw()
    bev = BEVGrid(cells=8)
    got = corrupted_queries(bev, raw, C.YawRotation(angle_deg=None), seed=3)
    for row, i in enumerate(np.flatnonzero(raw.layout.is_query)):
        angle = np.random.default_rng([3, element_key(raw.layout.rel_path[i]), 0xC0AA]).uniform(0.0, 360.0)
        np.testing.assert_allclose(got[row], bev.describe(_turn(raw.clouds[i], angle)), atol=1e-6)
    assert corruption_rng(3, 11).uniform() == np.random.default_rng([3, 11, 0xC0AA]).uniform()
    assert not np.allclose(got, corrupted_queries(bev, raw, C.YawRotation(angle_deg=None), seed=4))


def _brute_ar1(baseline, raw: SimpleNamespace, queries: list[np.ndarray]) -> float:
    """AR@1 of one query run against one database run: % of queries whose nearest database cloud (the
    baseline's distance) is the same place."""
    db = np.stack([baseline.describe(c) for c in raw.clouds[:N_PLACES]])
    q = np.stack([baseline.describe(c) for c in queries])
    top1 = baseline.rank(q, db, 1)[:, 0]
    return 100.0 * float(np.mean(top1 == np.arange(N_PLACES)))


@pytest.mark.parametrize("deg", [90.0, 180.0])
def test_rotation_rows_are_the_protocol_on_hand_rotated_queries(deg):
    raw = _raw()
    corruptions = {f"yaw_{deg:g}": C.YawRotation(angle_deg=deg), "cloud_missing": C.CloudMissing()}
    for baseline in (BEVGrid(cells=8), ScanContext(rings=10, sectors=60, max_radius=1.3, num_candidates=6)):
        desc = np.stack([baseline.describe(c) for c in raw.clouds])
        rows = robustness(baseline, raw, desc, corruptions, seed=0)
        turned = [_turn(raw.clouds[i], deg) for i in np.flatnonzero(raw.layout.is_query)]
        yaw, missing = rows[0]["cloud"], rows[1]["cloud"]
        assert yaw["used"] == "cloud" and yaw["ar1"] == pytest.approx(_brute_ar1(baseline, raw, turned))
        assert missing == {"ar1": None, "ar1p": None, "used": None}  # no cloud: a cloud baseline cannot answer
        assert rows[0]["description"] == f"yaw_rotation (angle_deg={deg})"
        if isinstance(baseline, ScanContext):  # rotation-invariant by design: a multiple of its 6-degree sectors
            assert yaw["ar1"] == 100.0
    assert _brute_ar1(BEVGrid(cells=8), raw, [_turn(raw.clouds[i], 90.0) for i in range(N_PLACES, 2 * N_PLACES)]) < 50.0


@pytest.mark.slow
def test_baseline_command_scores_rotated_queries_and_directions(tiny_pnv, tmp_path):
    """baseline.py on the tiny dataset: ``robustness`` rows in eval.py's shape, the clean row's numbers kept, the
    split by direction ranked by the baseline; an unknown corruption is refused at start, naming the key."""
    import json

    from tinyrun import run_hydra_main, run_script, tiny_overrides

    run = tmp_path / "run"
    common = tiny_overrides(tiny_pnv, tmp_path, run, data_only=True) + ["baseline=scan_context", "tune=false"]
    proc = run_script(
        "baseline.py",
        common
        + ["eval.corruptions=[yaw_90,yaw_random,cloud_missing]", "eval/directions=split", f"hydra.run.dir={run}"],
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads((run / "results.json").read_text())
    rows = {r["corruption"]: r for r in doc["robustness"]}
    assert list(rows) == ["yaw_90", "yaw_random", "cloud_missing"]
    assert rows["yaw_90"]["cloud"]["used"] == "cloud" and 0 <= rows["yaw_90"]["cloud"]["ar1"] <= 100
    assert rows["cloud_missing"]["cloud"]["ar1"] is None
    split = doc["directions"]["heads"]["cloud"]
    assert split["same"]["num_queries"] + split["reverse"]["num_queries"] == sum(doc["directions"]["counts"].values())
    assert "Degraded queries" in proc.stdout and "revisits by direction" in proc.stdout
    bad = run_hydra_main("baseline.py", common + ["eval.corruptions=[yaw_45]", f"hydra.run.dir={tmp_path / 'bad'}"])
    assert bad.returncode != 0 and "eval.corruptions" in bad.stderr
