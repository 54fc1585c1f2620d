"""Retrieval galleries and failure maps: the ranking against a brute-force oracle on hand-made descriptors, and
the pictures of a tiny trained run (``report.py --gallery / --map``): their sizes, and that a false match is
framed red and a true one green, judged by the ground distance and by ``results.json``'s ``pair_top1``."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import evaluate
from minklocpp.reporting.gallery import FALSE, QUERY, TRUE, GalleryGeometry, render_query
from minklocpp.reporting.maps import PANEL_PX, WRONG_GID, failure_map, query_success
from minklocpp.reporting.retrievals import (
    compute_retrievals,
    gallery_queries,
    gallery_row,
    load_run_descriptors,
    macro_ar1,
)
from minklocpp.reporting.thumbnails import ElementThumbnails, bird_eye_view
from tinydata import REPO
from tinyrun import run_script

RADIUS = 25.0


# --------------------------------------------------------------------------- hand-made data


def _hand_layout(seed: int = 0) -> tuple[EvalLayout, np.ndarray]:
    """3 runs over 12 places 20 m apart (database: every place, queries: every other one), 4-d descriptors
    near each place's code with noise: some top-1s right, some wrong."""
    rng = np.random.default_rng(seed)
    codes = rng.normal(size=(12, 4))
    runs, pos, is_q, desc, paths = [], [], [], [], []
    for r in range(3):
        for q, places in ((False, range(12)), (True, range(0, 12, 2))):
            for p in places:
                runs.append(r)
                pos.append((20.0 * p + rng.normal(0, 1), rng.normal(0, 1)))
                is_q.append(q)
                desc.append(codes[p] + rng.normal(0, 0.9, 4))
                paths.append(f"loc/run{r}/{'q' if q else 'db'}/{p:04d}.bin")
    layout = EvalLayout.from_positions(np.array(runs), np.array(pos), np.array(is_q), RADIUS, paths)
    return layout, np.array(desc)


def test_retrievals_rank_as_brute_force_and_match_the_protocol():
    layout, desc = _hand_layout()
    r = compute_retrievals(layout, desc, k=5)
    assert len(r) > 0
    for row in range(len(r)):
        q, m = int(r.query[row]), int(r.database_run[row])
        db = layout.database_elements(m)
        dist = np.sqrt(((desc[db] - desc[q]) ** 2).sum(axis=1))
        order = db[np.lexsort((np.arange(len(db)), dist))[:5]]
        np.testing.assert_array_equal(r.neighbours[row], order)
        np.testing.assert_allclose(r.distances[row], np.sort(dist)[:5])
        local = layout.truth[int(layout.run[q])][int(layout.local_index[q])][m]
        truth = set(layout.database_elements(m)[local].tolist())
        assert r.correct[row].tolist() == [int(e) in truth for e in order]
    ev = evaluate(layout, desc)
    assert macro_ar1(layout, r) == pytest.approx(ev.ar1)
    assert not r.top1.all() and r.top1.any()  # the hand-made noise gives both


def test_gallery_queries_are_chosen_by_identity_not_by_order():
    layout, desc = _hand_layout()
    chosen = [layout.rel_path[e] for e in gallery_queries(layout, compute_retrievals(layout, desc), 4)]
    # the same set in reverse element order (and other descriptors) picks the same submaps
    rev = np.arange(len(layout))[::-1]
    layout2 = EvalLayout.from_positions(
        layout.run[rev], layout.position[rev], layout.is_query[rev], RADIUS, [layout.rel_path[i] for i in rev]
    )
    other = compute_retrievals(layout2, np.random.default_rng(5).normal(size=(len(layout), 4)))
    assert [layout2.rel_path[e] for e in gallery_queries(layout2, other, 4)] == chosen
    assert len(set(chosen)) == 4 and all("/q/" in p for p in chosen)


def test_gallery_row_takes_the_next_run_with_a_true_neighbour():
    layout, desc = _hand_layout()
    r = compute_retrievals(layout, desc)
    for q in np.unique(r.query):
        own = int(layout.run[q])
        covered = [m for m in range(3) if m != own and len(layout.truth[own][int(layout.local_index[q])][m])]
        expected = min(covered, key=lambda m: (m - own) % 3)
        assert r.database_run[gallery_row(layout, r, int(q))] == expected


def test_bird_eye_view_puts_forward_up_and_left_left():
    pts = np.array([[0.9, 0.0, 0.5], [0.0, 0.9, -0.5]])  # ahead (high), to the left (low)
    img = bird_eye_view(pts, 20)
    assert img.shape == (20, 20, 3)
    lit = np.argwhere(img.sum(axis=2) != sum((24, 24, 32)))
    assert {tuple(x) for x in lit} == {(0, 10), (10, 0)}
    assert img[0, 10, 0] > img[10, 0, 0]  # the higher point is the yellower (more red)


def test_failure_map_draws_every_false_top1_as_a_red_line():
    layout, desc = _hand_layout()
    retr = {"cloud": compute_retrievals(layout, desc), "image": compute_retrievals(layout, desc[:, ::-1] ** 2)}
    fig = failure_map(layout, retr, "hand-made")
    assert tuple(int(v) for v in fig.get_size_inches() * fig.dpi) == (PANEL_PX[0] * 2, PANEL_PX[1])
    origin = layout.position.min(axis=0)
    for ax, (head, r) in zip(fig.axes, retr.items()):
        (lines,) = [c for c in ax.collections if c.get_gid() == WRONG_GID]
        segs = {tuple(np.round(s, 6).ravel()) for s in lines.get_segments()}
        wrong = np.flatnonzero(~r.top1)
        assert len(lines.get_segments()) == len(wrong) > 0
        for row in wrong:
            a = (layout.position[r.query[row]] - origin)[::-1]
            b = (layout.position[r.neighbours[row, 0]] - origin)[::-1]
            assert tuple(np.round(np.concatenate([a, b]), 6)) in segs
        assert np.allclose(lines.get_colors()[0][:3], (225 / 255, 30 / 255, 30 / 255))
    q, share = query_success(retr["cloud"])
    assert ((share >= 0) & (share <= 1)).all() and len(q) == len(np.unique(retr["cloud"].query))


# --------------------------------------------------------------------------- a tiny trained run


@pytest.fixture(scope="module")
def tiny_views(trained_run, tmp_path_factory):
    """``report.py --gallery --n 4 --map`` on the shared tiny run, once for the module."""
    tmp, run, _ = trained_run
    out = tmp_path_factory.mktemp("views") / "figures"
    proc = run_script("report.py", [str(run), "--gallery", "--n", "4", "--map", "--plots", str(out)])
    assert proc.returncode == 0, proc.stderr[-3000:]
    return tmp, run, out, proc


def _thumbs(tiny_pnv: dict, tmp: Path) -> ElementThumbnails:
    from minklocpp.data.datasets import ImageLookup
    from minklocpp.data.formats import read_lidar2image_index

    index = read_lidar2image_index(tmp / "prepared" / "lidar2image_ndx.pickle")
    return ElementThumbnails(tiny_pnv["root"], ImageLookup(str(tiny_pnv["image_root"]), "{run}/{timestamp}.png", index))


def test_report_writes_the_gallery_and_the_map_of_a_run(tiny_views):
    _, run, out, proc = tiny_views
    slug = run.name
    files = sorted((out / slug / "gallery").glob("q*.png"))
    assert len(files) == 4, proc.stderr
    geo = GalleryGeometry()
    for f in files:
        with Image.open(f) as im:
            assert im.size == geo.size(3, 5, camera=True)
    with Image.open(out / slug / "map.png") as im:
        assert im.size == (PANEL_PX[0] * 3, PANEL_PX[1])
    assert "report: wrote" in proc.stderr


def test_a_false_match_is_framed_red_and_a_true_one_green(tiny_views, tiny_pnv):
    tmp, run, _, _ = tiny_views
    rd = load_run_descriptors(run, RADIUS)
    retr = {h: compute_retrievals(rd.layout, rd.descriptors[h]) for h in rd.heads}
    res = json.loads((run / "results.json").read_text())
    thumbs, seen_false, seen_true = _thumbs(tiny_pnv, tmp), 0, 0
    for q in gallery_queries(rd.layout, retr["fused"], 6):
        panel = render_query(rd.layout, retr, int(q), thumbs)
        assert panel.image.shape == (*GalleryGeometry().size(3, 5, True)[::-1], 3)
        x0, y0, _, _ = panel.boxes[("query", 0)]
        assert tuple(panel.image[y0 + 1, x0 + 1]) == QUERY
        m, n = panel.database_run, int(rd.layout.run[q])
        # the oracle of the top-1: results.json's pair_top1, the queries of run n with a true neighbour in m in order
        evaluated = [e for i, e in enumerate(rd.layout.query_elements(n)) if len(rd.layout.truth[n][i][m])]
        for head in rd.heads:
            top1 = res[head]["pair_top1"][m][n][evaluated.index(int(q))] == "1"
            assert panel.correct[(head, 0)] == top1
            for rank in range(5):
                e = int(retr[head].neighbours[gallery_row(rd.layout, retr[head], int(q)), rank])
                metres = np.linalg.norm(rd.layout.position[e] - rd.layout.position[q])
                x0, y0, x1, y1 = panel.boxes[(head, rank)]
                colour = tuple(panel.image[y0 + 1, x0 + 1])
                assert colour == tuple(panel.image[y1 - 1, x1 - 1])
                if metres > RADIUS + 1e-9:  # farther than the radius: never a true neighbour
                    assert colour == FALSE
                    seen_false += 1
                elif rank == 0 and top1:
                    assert colour == TRUE
                    seen_true += 1
    assert seen_false > 0 and seen_true > 0


def _report(argv: list[str], monkeypatch, capsys) -> tuple[int, str]:
    """``src/report.py`` in this process (its command line is run once by ``tiny_views``): exit code, stderr."""
    spec = importlib.util.spec_from_file_location("_report_entry", REPO / "src" / "report.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(sys, "argv", ["report.py", *argv])
    code = module.main()
    return code, capsys.readouterr().err


def test_only_wrong_draws_only_false_top1s(tiny_views, tmp_path, monkeypatch, capsys):
    _, run, _, _ = tiny_views
    out = tmp_path / "wrong"
    code, err = _report([str(run), "--gallery", "--only-wrong", "--n", "20", "--plots", str(out)], monkeypatch, capsys)
    assert code == 0, err[-3000:]
    rd = load_run_descriptors(run, RADIUS)
    fused = compute_retrievals(rd.layout, rd.descriptors["fused"])
    wrong = {
        f"q_run{int(rd.layout.run[q])}_{int(rd.layout.local_index[q])}"
        for q in np.unique(fused.query)
        if not fused.top1[gallery_row(rd.layout, fused, int(q))]
    }
    drawn = {"q_" + f.stem.split("_", 1)[1] for f in (out / run.name / "gallery").glob("q*.png")}
    assert drawn == wrong


def test_report_refuses_views_options_without_gallery(trained_run, monkeypatch, capsys):
    _, run, _ = trained_run
    code, err = _report([str(run), "--only-wrong"], monkeypatch, capsys)
    assert code == 1 and "--only-wrong and --n go with --gallery" in err
    code, err = _report([str(run), "--gallery", "--n", "0"], monkeypatch, capsys)
    assert code == 1 and "--n=0" in err
