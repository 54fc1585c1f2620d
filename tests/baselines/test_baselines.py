"""Training-free baselines against brute-force references on hand-made data."""

from __future__ import annotations

import numpy as np
import pytest

from minklocpp.baselines import HOG, BEVGrid, DistanceFusion, ScanContext, TinyImage, l2_rank
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import evaluate


def brute_scan_context(points: np.ndarray, rings: int, sectors: int, max_radius: float) -> np.ndarray:
    """Loop over points: ring = floor(rho / R * rings), sector = floor((atan2 + pi) / 2 pi * sectors), max of z + 1."""
    m = np.zeros((rings, sectors))
    for x, y, z in points:
        rho = np.hypot(x, y)
        if rho >= max_radius:
            continue
        r = min(int(rho / max_radius * rings), rings - 1)
        s = min(int((np.arctan2(y, x) + np.pi) / (2 * np.pi) * sectors), sectors - 1)
        m[r, s] = max(m[r, s], z + 1.0)
    return m


def brute_shift_distance(a: np.ndarray, b: np.ndarray) -> float:
    """min over shifts of 1 - mean cosine of the columns non-empty in both."""
    best = np.inf
    for s in range(a.shape[1]):
        bs = np.roll(b, -s, axis=1)
        cos, n = 0.0, 0
        for j in range(a.shape[1]):
            na, nb = np.linalg.norm(a[:, j]), np.linalg.norm(bs[:, j])
            if na > 0 and nb > 0:
                cos += a[:, j] @ bs[:, j] / (na * nb)
                n += 1
        best = min(best, 1 - cos / n if n else 1.0)
    return best


def test_scan_context_binning_matches_brute_force():
    rng = np.random.default_rng(0)
    pts = rng.uniform(-1, 1, (500, 3))
    sc = ScanContext(rings=7, sectors=13, max_radius=0.9)
    got = sc.describe(pts).reshape(7, 13)
    np.testing.assert_allclose(got, brute_scan_context(pts, 7, 13, 0.9), rtol=1e-6)


def test_scan_context_hand_placed_points():
    sc = ScanContext(rings=2, sectors=4, max_radius=1.0)
    # angle +pi/4 + pi = sector 2 of 4; radius 0.3 -> ring 0; z = 0.5 -> 1.5
    pts = np.array(
        [
            [0.3 * np.cos(np.pi / 4), 0.3 * np.sin(np.pi / 4), 0.5],
            [0.3 * np.cos(np.pi / 4), 0.3 * np.sin(np.pi / 4), 0.2],  # same bin, lower: max keeps 1.5
            [-0.7, 0.0, -0.5],  # rho 0.7 -> ring 1, angle pi -> sector 3 (clipped from 4)
            [2.0, 0.0, 0.9],
        ]
    )  # outside max_radius: ignored
    m = sc.describe(pts).reshape(2, 4)
    expected = np.zeros((2, 4))
    expected[0, 2] = 1.5
    expected[1, 3] = 0.5
    np.testing.assert_allclose(m, expected, rtol=1e-6)


def test_scan_context_shift_distance_matches_brute_force_and_is_rotation_invariant():
    rng = np.random.default_rng(1)
    sc = ScanContext(rings=5, sectors=12, max_radius=1.0)
    clouds = [rng.uniform(-1, 1, (300, 3)) for _ in range(4)]
    d = np.stack([sc.describe(c) for c in clouds])
    full = sc.distances(d[:2], d)
    for i in range(2):
        for j in range(4):
            ref = brute_shift_distance(d[i].reshape(5, 12), d[j].reshape(5, 12))
            assert full[i, j] == pytest.approx(ref, abs=1e-6)  # float32 descriptors
    # a rotation about z by a whole number of sectors shifts the columns: distance 0
    a = 3 * 2 * np.pi / 12
    rot = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    # keep points away from sector borders so the rotation maps bins onto bins exactly
    theta = (rng.integers(0, 12, 300) + 0.5) * 2 * np.pi / 12 - np.pi
    rho = rng.uniform(0.05, 0.95, 300)
    base = np.c_[rho * np.cos(theta), rho * np.sin(theta), rng.uniform(-1, 1, 300)]
    q, r = sc.describe(base), sc.describe(base @ rot.T)
    assert not np.allclose(q, r)
    assert sc.distances(q[None], r[None])[0, 0] == pytest.approx(0.0, abs=1e-9)


def test_scan_context_rank_reranks_ring_key_candidates():
    rng = np.random.default_rng(2)
    sc = ScanContext(rings=4, sectors=8, num_candidates=3)
    db = np.stack([sc.describe(rng.uniform(-1, 1, (200, 3))) for _ in range(6)])
    q = db[[4]] + 0.0
    ranks = sc.rank(q, db, 6)
    keys = np.square(sc.ring_keys(q)[:, None] - sc.ring_keys(db)[None]).sum(-1)[0]
    cands = np.argsort(keys, kind="stable")[:3]
    full = sc.distances(q, db)[0]
    assert ranks[0, 0] == 4
    assert list(ranks[0, :3]) == sorted(cands, key=lambda j: (full[j], j))
    assert list(ranks[0, 3:]) == list(np.argsort(keys, kind="stable")[3:])


def test_bev_grid_against_loop():
    pts = np.array([[-0.99, -0.99, 0.0], [-0.98, -0.97, 0.5], [0.99, 0.99, -0.5]])
    g = BEVGrid(cells=2, height_weight=1.0).describe(pts)
    occ = np.log1p(np.array([2.0, 0, 0, 1.0]))
    height = np.array([1.5, 0, 0, 0.5])
    np.testing.assert_allclose(g, np.r_[occ / np.linalg.norm(occ), height / np.linalg.norm(height)], rtol=1e-6)


def test_tiny_image_is_brightness_and_contrast_invariant():
    rng = np.random.default_rng(3)
    img = rng.integers(40, 200, (32, 48, 3)).astype(np.uint8)
    t = TinyImage(height=8, width=12)
    a = t.describe(img)
    b = t.describe((img.astype(np.float64) * 0.5 + 20).round().astype(np.uint8))
    assert a.shape == (96,)
    assert np.linalg.norm(a) == pytest.approx(1.0, abs=1e-5)
    assert np.abs(a - b).max() < 0.02


def test_hog_orientation_of_a_vertical_edge():
    img = np.zeros((16, 16, 3), dtype=np.uint8)
    img[:, 8:] = 255  # a vertical edge: horizontal gradient, orientation 0 degrees
    h = HOG(height=16, width=16, cell=8, bins=4).describe(img).reshape(-1, 4)
    nz = h[h.sum(axis=1) > 0]
    assert len(nz) and np.all(nz.argmax(axis=1) == 0)
    with pytest.raises(ValueError, match="multiples of baseline.cell"):
        HOG(height=20, width=16, cell=8)


def test_ranker_path_equals_the_l2_protocol():
    rng = np.random.default_rng(4)
    run = np.repeat([0, 1, 2], 10)
    is_query = np.tile(np.r_[np.zeros(6, bool), np.ones(4, bool)], 3)
    pos = np.tile(np.c_[np.arange(10) * 10.0, np.zeros(10)], (3, 1)) + rng.normal(0, 1, (30, 2))
    layout = EvalLayout.from_positions(run, pos, is_query, radius=12.0)
    desc = rng.normal(size=(30, 5))
    a = evaluate(layout, desc)
    b = evaluate(layout, desc, ranker=lambda db, q, k: l2_rank(desc[q], desc[db], k))
    np.testing.assert_allclose(a.recall_at_n, b.recall_at_n)
    assert a.ar1p == b.ar1p and np.isnan(b.average_similarity)


def test_distance_fusion_weights_select_a_modality():
    rng = np.random.default_rng(5)
    fusion = DistanceFusion(cloud=BEVGrid(cells=4), image=TinyImage(height=4, width=4), image_weight=0.0)
    items = [(rng.uniform(-1, 1, (100, 3)), rng.integers(0, 255, (8, 8, 3)).astype(np.uint8)) for _ in range(5)]
    d = np.stack([fusion.describe(x) for x in items])
    cloud_only = l2_rank(d[:, :32], d[:, :32], 5)
    np.testing.assert_array_equal(fusion.rank(d, d, 5), cloud_only)
    fusion.image_weight = 1.0
    np.testing.assert_array_equal(fusion.rank(d, d, 5), l2_rank(d[:, 32:], d[:, 32:], 5))
    with pytest.raises(ValueError, match="image_weight"):
        DistanceFusion(cloud=BEVGrid(), image=TinyImage(), image_weight=1.5)


def test_baseline_command_writes_a_run_tuned_on_val(tiny_pnv, tmp_path):
    import json

    from tinyrun import run_hydra_main, run_script, tiny_overrides

    run = tmp_path / "run"
    proc = run_script(
        "baseline.py",
        tiny_overrides(tiny_pnv, tmp_path, run, data_only=True)
        + [
            "baseline=bev_grid",
            "baseline.grid.cells=[2,4]",
            "baseline.grid.height_weight=[0.0,1.0]",
            f"hydra.run.dir={run}",
        ],
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads((run / "results.json").read_text())
    assert doc["primary"] == "cloud" and doc["baseline"]["tuned_on"] == "val" and len(doc["baseline"]["tuning"]) == 4
    best = max(doc["baseline"]["tuning"], key=lambda t: (t["val_ar1"], t["val_ar1p"]))["params"]
    assert doc["baseline"]["params"] == {**best}
    assert 0 <= doc["cloud"]["ar1"] <= 100 and doc["cloud"]["num_queries"] > 0
    d = np.load(run / "descriptors.npz")
    assert d["cloud"].shape == (len(d["run"]), 2 * best["cells"] ** 2)
    assert "AR@1" in proc.stdout
    bad = run_hydra_main(
        "baseline.py",
        tiny_overrides(tiny_pnv, tmp_path, tmp_path / "bad", data_only=True)
        + ["baseline=bev_grid", "baseline.grid.nope=[1]"],
    )
    assert bad.returncode != 0 and "baseline.grid.nope" in bad.stderr
