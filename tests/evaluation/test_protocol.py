"""The vectorised PointNetVLAD protocol against a plain-Python copy of the original ``get_recall`` loop."""

from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

from minklocpp.data.layout import EvalLayout, ground_truth_within
from minklocpp.evaluation.protocol import RecallResult, evaluate, one_percent_k

# --------------------------------------------------------------------------- the oracle


def _oracle_get_recall(m, n, database_vectors, query_vectors, query_sets):
    """``get_recall(m, n)`` of PointNetVLAD / MinkLoc++ ``eval/evaluate.py``, written out in plain Python.

    Deviations (documented in the protocol module): a KD-tree is replaced by sorting all distances with
    ties by lower index; a database smaller than 25 is retrieved whole; a pair without evaluated
    queries returns None instead of dividing by zero.
    """
    database_output = database_vectors[m]
    queries_output = query_vectors[n]
    if len(database_output) == 0:
        return None
    num_neighbors = 25
    recall = [0] * num_neighbors
    top1_similarity_score = []
    one_percent_retrieved = 0
    threshold = max(int(round(len(database_output) / 100.0)), 1)
    num_evaluated = 0
    top1 = ""  # one character per evaluated query: is its nearest database element a true neighbour
    for i in range(len(queries_output)):
        true_neighbors = query_sets[n][i][m]
        if len(true_neighbors) == 0:
            continue
        num_evaluated += 1
        q = [float(v) for v in queries_output[i]]
        dist = []
        for j in range(len(database_output)):
            d = [float(v) for v in database_output[j]]
            dist.append(sum((a - b) * (a - b) for a, b in zip(q, d)))
        indices = sorted(range(len(database_output)), key=lambda j: (dist[j], j))[:num_neighbors]
        top1 += "1" if indices[0] in true_neighbors else "0"
        for j in range(len(indices)):
            if indices[j] in true_neighbors:
                if j == 0:
                    top1_similarity_score.append(sum(a * float(b) for a, b in zip(q, database_output[indices[j]])))
                recall[j] += 1
                break
        if len(set(indices[0:threshold]).intersection(set(true_neighbors))) > 0:
            one_percent_retrieved += 1
    if num_evaluated == 0:
        return None
    one_percent_recall = (one_percent_retrieved / float(num_evaluated)) * 100
    recall = (np.cumsum(recall) / float(num_evaluated)) * 100
    return recall, top1_similarity_score, one_percent_recall, num_evaluated, top1


def _oracle(database_sets, query_sets, database_vectors, query_vectors):
    """``evaluate_dataset`` of the original: macro average over ordered run pairs (database run outer)."""
    recall = np.zeros(25)
    count = 0
    similarity = []
    one_percent_recall = []
    pair_ar1 = np.full((len(query_sets), len(query_sets)), np.nan)
    pair_top1 = [[None] * len(query_sets) for _ in query_sets]
    num_queries = 0
    for i in range(len(query_sets)):
        for j in range(len(query_sets)):
            if i == j:
                continue
            out = _oracle_get_recall(i, j, database_vectors, query_vectors, query_sets)
            if out is None:
                continue
            pair_recall, pair_similarity, pair_opr, n_eval, pair_top1[i][j] = out
            recall += np.array(pair_recall)
            count += 1
            one_percent_recall.append(pair_opr)
            similarity.extend(pair_similarity)
            pair_ar1[i, j] = pair_recall[0]
            num_queries += n_eval
    return {
        "ave_recall": recall / count if count else np.full(25, np.nan),
        "ave_one_percent_recall": float(np.mean(one_percent_recall)) if count else math.nan,
        "average_similarity": float(np.mean(similarity)) if similarity else math.nan,
        "num_pairs": count,
        "num_queries": num_queries,
        "pair_ar1": pair_ar1,
        "pair_top1": pair_top1,
    }


def _split(layout: EvalLayout, x: np.ndarray):
    """Per-run database / query descriptor lists, as the original code holds them."""
    db = [x[layout.database_elements(r)] for r in range(layout.num_runs)]
    qs = [x[layout.query_elements(r)] for r in range(layout.num_runs)]
    return db, qs


def _assert_matches_oracle(layout: EvalLayout, x: np.ndarray) -> RecallResult:
    res = evaluate(layout, x)
    database_sets, query_sets = layout.to_pnv()
    ref = _oracle(database_sets, query_sets, *_split(layout, x))
    assert res.num_pairs == ref["num_pairs"]
    assert res.num_queries == ref["num_queries"]
    # Same counts and the same float operations in the same order: bit-identical.
    np.testing.assert_array_equal(res.recall_at_n, ref["ave_recall"])
    assert res.ar1 == ref["ave_recall"][0] or (math.isnan(res.ar1) and math.isnan(ref["ave_recall"][0]))
    assert res.ar1p == ref["ave_one_percent_recall"] or (
        math.isnan(res.ar1p) and math.isnan(ref["ave_one_percent_recall"])
    )
    np.testing.assert_array_equal(res.pair_ar1, ref["pair_ar1"])
    assert res.pair_top1 == ref["pair_top1"]  # per-query top-1 hits, the input of paired statistics
    np.testing.assert_allclose(res.average_similarity, ref["average_similarity"], rtol=1e-12, equal_nan=True)
    return res


# --------------------------------------------------------------------------- data generators


def _route_layout(rng, num_runs, db_sizes, query_sizes, length=600.0, radius=25.0):
    """Runs along one straight route: database spread over it, queries in its first half."""
    runs, pos, is_q = [], [], []
    for r in range(num_runs):
        nd, nq = db_sizes[r], query_sizes[r]
        pos.append(np.stack([rng.uniform(0, length, nd), rng.normal(0, 3, nd)], 1))
        pos.append(np.stack([rng.uniform(0, length / 2, nq), rng.normal(0, 3, nq)], 1))
        runs += [r] * (nd + nq)
        is_q += [False] * nd + [True] * nq
    return EvalLayout.from_positions(np.array(runs), np.concatenate(pos), np.array(is_q, dtype=bool), radius)


def _place_descriptors(rng, layout, dim, noise, cell=15.0):
    """Descriptors from a latent vector per place cell along the route plus per-element noise."""
    cells = np.floor(layout.position[:, 0] / cell).astype(int)
    latent = rng.normal(size=(cells.max() + 2, dim))
    w = (layout.position[:, 0] / cell - cells)[:, None]
    return (1 - w) * latent[cells] + w * latent[cells + 1] + noise * rng.normal(size=(len(layout), dim))


# --------------------------------------------------------------------------- protocol vs oracle


@pytest.mark.parametrize(
    "seed, num_runs, db_sizes, query_sizes, dim, noise",
    [
        (0, 3, [40, 35, 50], [15, 12, 20], 8, 0.3),
        (1, 4, [30, 1, 7, 60], [10, 8, 6, 12], 4, 0.5),
        (2, 2, [150, 149], [40, 30], 16, 0.4),
        (3, 5, [26, 25, 24, 30, 2], [6, 5, 7, 4, 3], 3, 0.2),
    ],
)
def test_random_data_matches_oracle(seed, num_runs, db_sizes, query_sizes, dim, noise):
    rng = np.random.default_rng(seed)
    layout = _route_layout(rng, num_runs, db_sizes, query_sizes)
    x = _place_descriptors(rng, layout, dim, noise)
    res = _assert_matches_oracle(layout, x)
    assert 0 < res.ar1 < 100  # a meaningful comparison, not all-hit or all-miss
    for dtype in (np.float32, np.float64):
        _assert_matches_oracle(layout, x.astype(dtype))


def _tied_layout(rng, num_runs, db_size, query_size, p_true=0.2):
    """A layout with explicit random ground truth (positions unused), through the PNV dict format."""
    database_sets = [
        {i: {"query": f"r{r}/db/{i}.bin", "northing": 0.0, "easting": float(i)} for i in range(db_size[r])}
        for r in range(num_runs)
    ]
    query_sets = []
    for n in range(num_runs):
        qs = {}
        for i in range(query_size[n]):
            e = {"query": f"r{n}/q/{i}.bin", "northing": 1.0, "easting": float(i)}
            for m in range(num_runs):
                if m != n:
                    e[m] = [j for j in range(db_size[m]) if rng.random() < p_true]
            qs[i] = e
        query_sets.append(qs)
    return EvalLayout.from_pnv(database_sets, query_sets)


@pytest.mark.parametrize("seed, levels, dim, db_size", [(0, 2, 4, 60), (1, 3, 2, 40), (2, 2, 3, 30), (3, 4, 2, 200)])
def test_exact_ties_ranked_by_lower_index(seed, levels, dim, db_size):
    """Integer descriptors with few distinct values: massive exact ties, also across rank 25."""
    rng = np.random.default_rng(seed)
    layout = _tied_layout(rng, 3, [db_size, db_size // 2, 7], [20, 15, 10], p_true=0.1)
    x = rng.integers(0, levels, size=(len(layout), dim)).astype(np.float64)
    _assert_matches_oracle(layout, x)
    # The same ties with an offset and scale that float32 cannot represent around zero.
    _assert_matches_oracle(layout, 1e4 + 0.25 * x)


def _single_query_layout(db_size: int, true: list[int]):
    """Run 0: a database of db_size; run 1: one query whose true neighbours in run 0 are ``true``."""
    database_sets = [
        {i: {"query": f"db/{i}", "northing": float(i), "easting": 0.0} for i in range(db_size)},
        {},
    ]
    query_sets = [{}, {0: {"query": "q/0", "northing": 0.0, "easting": 0.0, 0: list(true)}}]
    return EvalLayout.from_pnv(database_sets, query_sets)


def test_hand_made_tie_at_top1():
    """q = (1, 0); db0 = (0, 0) and db1 = (2, 0) are both at distance 1: db0 (lower index) ranks first."""
    layout = _single_query_layout(3, true=[1])
    x = np.array([[0.0, 0.0], [2.0, 0.0], [5.0, 5.0], [1.0, 0.0]])
    res = evaluate(layout, x)
    assert res.ar1 == 0.0
    np.testing.assert_array_equal(res.recall_at_n, [0.0] + [100.0] * 24)
    assert res.num_pairs == 1 and res.num_queries == 1
    assert math.isnan(res.average_similarity)
    # Both tied elements are true neighbours: top-1 is correct and the similarity is that of db0.
    res = evaluate(_single_query_layout(3, true=[0, 1]), x)
    assert res.ar1 == 100.0 and res.average_similarity == 0.0
    # Swap them: now db0 = (2, 0) ranks first, dot((1, 0), (2, 0)) = 2.
    res = evaluate(_single_query_layout(3, true=[0, 1]), x[[1, 0, 2, 3]])
    assert res.average_similarity == 2.0


def test_near_tie_below_float32_resolution():
    """A hit and a non-hit 1e-12 apart: float32 cannot order them, the exact float64 rule can."""
    rng = np.random.default_rng(5)
    base = rng.normal(size=(30, 16))
    q = rng.normal(size=16)
    base[0] = q + 0.1
    base[1] = base[0].copy()
    base[1][3] += 1e-12  # slightly farther than base[0] (and both far closer than anything else)
    for true, expect in (([1], 0.0), ([0], 100.0)):
        layout = _single_query_layout(30, true)
        x = np.vstack([base, q])
        assert evaluate(layout, x).ar1 == expect
        _assert_matches_oracle(layout, x)
    # Reversed indices: the closer one now has the higher index and must still rank first.
    layout = _single_query_layout(30, [1])
    x = np.vstack([base[[1, 0] + list(range(2, 30))], q])
    assert evaluate(layout, x).ar1 == 100.0


def test_near_tie_across_rank_25():
    """The 25th and 26th nearest differ by 1e-12: only the exact rule retrieves the closer one (a hit)."""
    dim, db_size = 4, 60
    db = np.zeros((db_size, dim))
    db[:24, 0] = np.sqrt(np.arange(1, 25))  # 24 clear non-hits at squared distance 1..24
    db[24] = [5.0, 0.0, 0.0, 1e-6]  # squared distance 25 + 1e-12, lower index, not a true neighbour
    db[25] = [5.0, 0.0, 0.0, 0.0]  # squared distance 25: the 25th nearest, the true neighbour
    db[26:, 0] = 100.0
    layout = _single_query_layout(db_size, true=[25])
    x = np.vstack([db, np.zeros((1, dim))])
    res = _assert_matches_oracle(layout, x)
    assert res.recall_at_n[23] == 0.0 and res.recall_at_n[24] == 100.0


def test_queries_without_positives_are_skipped():
    database_sets = [
        {i: {"query": f"a/{i}", "northing": 0.0, "easting": 0.0} for i in range(5)},
        {i: {"query": f"b/{i}", "northing": 0.0, "easting": 0.0} for i in range(5)},
    ]
    query_sets = [
        {
            0: {"query": "qa/0", "northing": 0.0, "easting": 0.0, 1: [2]},
            1: {"query": "qa/1", "northing": 0.0, "easting": 0.0, 1: []},
        },
        {0: {"query": "qb/0", "northing": 0.0, "easting": 0.0, 0: []}},
    ]
    layout = EvalLayout.from_pnv(database_sets, query_sets)
    rng = np.random.default_rng(0)
    x = rng.normal(size=(len(layout), 4))
    x[layout.query_elements(0)[0]] = x[layout.database_elements(1)[2]]  # exact match for the evaluated one
    res = _assert_matches_oracle(layout, x)
    # Pair (db 0, queries 1) has no evaluated query: skipped, not counted.
    assert res.num_pairs == 1 and res.num_queries == 1 and res.ar1 == 100.0 and res.ar1p == 100.0
    assert math.isnan(res.pair_ar1[0, 1]) and res.pair_ar1[1, 0] == 100.0
    assert res.pair_num_queries.tolist() == [[0, 0], [1, 0]]


def test_no_pair_evaluated_gives_nan_and_json_none():
    database_sets = [{0: {"query": "a", "northing": 0.0, "easting": 0.0}}, {}]
    query_sets = [{}, {0: {"query": "q", "northing": 0.0, "easting": 0.0, 0: []}}]
    layout = EvalLayout.from_pnv(database_sets, query_sets)
    res = evaluate(layout, np.zeros((len(layout), 3)))
    assert res.num_pairs == 0 and res.num_queries == 0
    assert math.isnan(res.ar1) and math.isnan(res.ar1p) and math.isnan(res.average_similarity)
    d = res.to_dict()
    assert d["ar1"] is None and d["recall_at_n"] == [None] * 25
    json.dumps(d, allow_nan=False)


@pytest.mark.parametrize("db_size", [1, 2, 24, 25])
def test_tiny_database_retrieves_all(db_size):
    """A database smaller than 25 is searched in full; Recall@N stays flat beyond its size."""
    rank = db_size - 1  # the only true neighbour is the farthest element
    layout = _single_query_layout(db_size, true=[rank])
    x = np.concatenate([np.arange(1, db_size + 1, dtype=np.float64), [0.0]])[:, None]  # db i at distance i + 1
    res = _assert_matches_oracle(layout, x)
    expected = [0.0] * rank + [100.0] * (25 - rank)
    np.testing.assert_array_equal(res.recall_at_n, expected)
    assert res.ar1p == (100.0 if rank == 0 else 0.0)


@pytest.mark.parametrize(
    "n, k",
    [
        (1, 1),
        (49, 1),
        (50, 1),
        (51, 1),
        (149, 1),
        (150, 2),
        (151, 2),
        (249, 2),
        (250, 2),
        (251, 3),
        (350, 4),
        (450, 4),
        (2600, 26),
    ],
)
def test_one_percent_k_rounds_half_to_even(n, k):
    assert one_percent_k(n) == k == max(int(round(n / 100.0)), 1)


@pytest.mark.parametrize(
    "db_size, rank, hit",
    [
        (149, 1, False),
        (150, 1, True),
        (151, 1, True),
        (250, 1, True),
        (250, 2, False),
        (251, 2, True),
        (2600, 24, True),
        (2600, 25, False),
    ],
)
def test_one_percent_recall_threshold(db_size, rank, hit):
    """The only true neighbour at 0-based rank ``rank``; k = max(round(N/100), 1), capped at 25 retrieved."""
    layout = _single_query_layout(db_size, true=[rank])
    x = np.concatenate([np.arange(1, db_size + 1, dtype=np.float64), [0.0]])[:, None]
    res = evaluate(layout, x)
    assert res.ar1p == (100.0 if hit else 0.0)
    if db_size < 300:
        _assert_matches_oracle(layout, x)


# --------------------------------------------------------------------------- layouts and ground truth


def _brute_truth(db_pos, q_pos, radius):
    return [
        np.array([j for j in range(len(db_pos)) if math.dist(q, db_pos[j]) <= radius], dtype=np.int64) for q in q_pos
    ]


def test_ground_truth_within_matches_brute_force_and_includes_the_radius():
    rng = np.random.default_rng(0)
    db = rng.uniform(0, 100, size=(80, 2))
    q = rng.uniform(0, 100, size=(30, 2))
    for got, ref in zip(ground_truth_within(db, q, 25.0), _brute_truth(db, q, 25.0)):
        np.testing.assert_array_equal(got, ref)
    edge = ground_truth_within(np.array([[25.0, 0.0], [25.000001, 0.0], [0.0, -25.0]]), np.zeros((1, 2)), 25.0)
    assert edge[0].tolist() == [0, 2]
    assert [len(t) for t in ground_truth_within(np.zeros((0, 2)), q[:3], 25.0)] == [0, 0, 0]


def test_from_positions_and_pnv_round_trip():
    rng = np.random.default_rng(1)
    num_runs, n = 4, 300
    runs = rng.integers(0, num_runs, n)
    is_q = rng.random(n) < 0.3
    pos = np.stack([rng.uniform(0, 300, n), rng.uniform(0, 60, n)], 1)
    paths = [f"run{r}/{i}.bin" for i, r in enumerate(runs)]
    a = EvalLayout.from_positions(runs, pos, is_q, radius=25.0, rel_paths=paths)
    for qn in range(num_runs):
        q_pos = pos[a.query_elements(qn)]
        for m in range(num_runs):
            ref = _brute_truth(pos[a.database_elements(m)], q_pos, 25.0) if m != qn else [np.zeros(0)] * len(q_pos)
            for i in range(len(q_pos)):
                np.testing.assert_array_equal(a.truth[qn][i][m], ref[i])
    database_sets, query_sets = pickle.loads(pickle.dumps(a.to_pnv()))
    b = EvalLayout.from_pnv(database_sets, query_sets)
    # b is in canonical order (run by run, database then queries); map a's elements onto it.
    order = np.concatenate([np.concatenate([a.database_elements(r), a.query_elements(r)]) for r in range(num_runs)])
    np.testing.assert_array_equal(b.run, a.run[order])
    np.testing.assert_array_equal(b.is_query, a.is_query[order])
    np.testing.assert_array_equal(b.local_index, a.local_index[order])
    np.testing.assert_array_equal(b.position, a.position[order])
    assert b.rel_path == [a.rel_path[e] for e in order]
    for qn in range(num_runs):
        for i in range(a.num_queries(qn)):
            for m in range(num_runs):
                np.testing.assert_array_equal(b.truth[qn][i][m], a.truth[qn][i][m])
    x = rng.normal(size=(n, 8))
    assert evaluate(b, x[order]).to_dict() == evaluate(a, x).to_dict()
    assert b.to_pnv() == (database_sets, query_sets)


def test_from_pnv_sorts_and_dedups_truth_and_orders_elements():
    database_sets = [
        {0: {"query": "a0", "northing": 1.0, "easting": 2.0}, 1: {"query": "a1", "northing": 3.0, "easting": 4.0}},
        {},
    ]
    query_sets = [
        {},
        {0: {"query": "q0", "northing": 5.0, "easting": 6.0, 0: [1, 0, 1], 1: [7]}},
    ]  # own-run key ignored
    layout = EvalLayout.from_pnv(database_sets, query_sets)
    assert layout.rel_path == ["a0", "a1", "q0"]
    assert layout.run.tolist() == [0, 0, 1] and layout.is_query.tolist() == [False, False, True]
    assert layout.local_index.tolist() == [0, 1, 0]
    assert layout.position.tolist() == [[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]
    assert layout.truth[1][0][0].tolist() == [0, 1] and layout.truth[1][0][1].tolist() == []


def _good_sets():
    database_sets = [
        {0: {"query": "a", "northing": 0.0, "easting": 0.0}},
        {0: {"query": "b", "northing": 0.0, "easting": 0.0}},
    ]
    query_sets = [
        {0: {"query": "qa", "northing": 0.0, "easting": 0.0, 1: [0]}},
        {0: {"query": "qb", "northing": 0.0, "easting": 0.0, 0: [0]}},
    ]
    return database_sets, query_sets


@pytest.mark.parametrize(
    "mutate, message",
    [
        (
            lambda d, q: q[0][0].__setitem__(1, [0, 1]),
            r"query run 0, index 0, key 1: index 1 is out of range for database run 1 \(1 entries\)",
        ),
        (lambda d, q: q[1][0].__setitem__(0, [-1]), r"query run 1, index 0, key 0: index -1 is out of range"),
        (lambda d, q: q[0][0].pop(1), r"query run 0, index 0: missing the ground-truth key 1"),
        (lambda d, q: q[0][0].__setitem__(5, [0]), r"query run 0, index 0: key 5 is not a run index"),
        (
            lambda d, q: q[0][0].__setitem__(1, [0.5]),
            r"query run 0, index 0, key 1: ground truth must be a flat list of int",
        ),
        (lambda d, q: d[1][0].pop("northing"), r"database run 1, index 0: missing key 'northing'"),
        (
            lambda d, q: d[0][0].__setitem__("easting", float("nan")),
            r"database run 0, index 0: northing/easting must be finite",
        ),
        (lambda d, q: d[0].__setitem__(3, d[0].pop(0)), r"database run 0: keys must be 0..0 in order, found key 3"),
        (lambda d, q: q.pop(), r"2 database runs but 1 query runs"),
    ],
)
def test_from_pnv_rejects_bad_input(mutate, message):
    database_sets, query_sets = _good_sets()
    EvalLayout.from_pnv(database_sets, query_sets)
    mutate(database_sets, query_sets)
    with pytest.raises(ValueError, match=message):
        EvalLayout.from_pnv(database_sets, query_sets)


def test_evaluate_rejects_bad_descriptors():
    layout = EvalLayout.from_pnv(*_good_sets())
    with pytest.raises(ValueError, match=r"descriptors must be \(4, D\)"):
        evaluate(layout, np.zeros((3, 2)))
    x = np.zeros((4, 2))
    x[2, 1] = np.inf
    with pytest.raises(
        ValueError, match=r"1 of 4 evaluation elements are not finite \(NaN or inf; the first is element 2: "
    ):
        evaluate(layout, x)
    with pytest.raises(ValueError, match=r"^the 'cloud' descriptors of 1 of 4 .*refused, not scored"):
        evaluate(layout, x, name="cloud")


def test_from_positions_rejects_bad_input():
    with pytest.raises(ValueError, match="bool"):
        EvalLayout.from_positions(np.array([0, 1]), np.zeros((2, 2)), np.array([0, 1]))
    with pytest.raises(ValueError, match="integer"):
        EvalLayout.from_positions(np.array([0.0, 1.0]), np.zeros((2, 2)), np.array([False, True]))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        EvalLayout.from_positions(np.array([0, 1]), np.zeros((2, 3)), np.array([False, True]))


def test_to_dict_is_json_safe():
    rng = np.random.default_rng(3)
    layout = _route_layout(rng, 3, [30, 20, 25], [10, 10, 10])
    res = evaluate(layout, _place_descriptors(rng, layout, 4, 0.3))
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["ar1"] == res.ar1 and len(d["recall_at_n"]) == 25
    assert d["pair_ar1"][0][0] is None  # a run is never paired with itself
    assert d["num_pairs"] == res.num_pairs == 6


def test_subset_layout_matches_a_layout_built_from_the_subset():
    rng = np.random.default_rng(3)
    runs = np.repeat(np.arange(3), 40)
    pos = np.c_[np.tile(np.arange(40) * 10.0, 3) + rng.normal(0, 2, 120), rng.normal(0, 2, 120)]
    is_q = np.tile(np.arange(40) % 3 == 0, 3)
    full = EvalLayout.from_positions(runs, pos, is_q, radius=25.0)
    keep = np.sort(rng.choice(len(full), 70, replace=False))
    sub = full.subset(keep)
    ref = EvalLayout.from_positions(full.run[keep], full.position[keep], full.is_query[keep], radius=25.0, num_runs=3)
    np.testing.assert_array_equal(sub.local_index, ref.local_index)
    for n in range(3):
        for i in range(len(sub.truth[n])):
            for m in range(3):
                if m != n:
                    assert sub.truth[n][i][m].tolist() == ref.truth[n][i][m].tolist()
    d = rng.normal(size=(len(full), 8))
    assert evaluate(sub, d[keep]).to_dict() == evaluate(ref, d[keep]).to_dict()
