"""Benchmark: the vectorised PointNetVLAD protocol vs the authors' per-query KD-tree loop.

An Oxford-sized synthetic evaluation set (23 runs along one shared route, ~400 database and ~130 query
submaps per run, 256-d descriptors from per-place latent vectors plus per-run appearance changes) is
evaluated by `minklocpp.evaluation.protocol.evaluate` and by a copy of the authors' ``get_recall`` loop
(a scikit-learn KDTree per (database, query) run pair, queried one query at a time). Both must give
identical AR@1, AR@1% and Recall@1..25. A second part measures the embedding of an evaluation set
by the suite's data module and model (the default CPU config on the synthetic benchmark, if it is
prepared): batched (the suite) against one element at a time (the authors' evaluation). Prints one
JSON object.

    python benchmarks/eval.py                # 23 runs, 3 repeats, plus embedding throughput
    python benchmarks/eval.py --quick        # 6 runs, small, 1 repeat of the slow reference
    python benchmarks/eval.py --no-embedding # the protocol only
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from typing import Any

import faiss
import numpy as np
from sklearn.neighbors import KDTree

from minklocpp.evaluation import retrieval
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import evaluate


def make_set(
    runs: int, db_per_run: int, dim: int, seed: int, test_fraction: float = 0.325
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Synthetic evaluation set.

    Every run drives the same route (length ``db_per_run * 20`` m, one submap every ~20 m from a random
    start offset, with a per-run lateral GPS offset and jitter). Queries are the run's submaps inside
    four test regions covering ``test_fraction`` of the route, with the same descriptor as their database
    copy (they are the same clouds, as in PointNetVLAD's pickles).

    Returns:
        runs (N,) int, positions (N, 2) float64, is_query (N,) bool, descriptors (N, dim) float32.
    """
    rng = np.random.default_rng(seed)
    length = db_per_run * 20.0
    cell = 10.0
    grid = rng.normal(size=(int(length / cell) + 3, dim))  # the place latent, every 10 m along the route
    starts = np.linspace(0.0, length, 5)[:4] + 0.1 * length  # four test regions of equal size
    region = test_fraction * length / 4
    run_l, pos_l, q_l, x_l = [], [], [], []
    for r in range(runs):
        s = np.arange(db_per_run) * 20.0 + rng.uniform(0, 20.0) + rng.normal(0, 1.5, db_per_run)
        s = np.clip(s, 0, length)
        lateral = rng.normal(0, 3.0) + rng.normal(0, 1.0, db_per_run)
        # The route bends: a sine on top of the straight line, so the 2-D geometry is not degenerate.
        pos = np.stack([s, 50.0 * np.sin(s / 400.0) + lateral], 1)
        g = s / cell
        i0 = np.floor(g).astype(int)
        w = (g - i0)[:, None]
        place = (1 - w) * grid[i0] + w * grid[i0 + 1]
        appearance = 0.35 * rng.normal(size=dim)  # season / weather of this run
        drift = 0.3 * rng.normal(size=(int(length / 200) + 2, dim))  # slowly changing along this run
        j = s / 200.0
        j0 = np.floor(j).astype(int)
        v = (j - j0)[:, None]
        local = (1 - v) * drift[j0] + v * drift[j0 + 1]
        z = place + appearance + local + 0.4 * rng.normal(size=(db_per_run, dim))
        x = np.log1p(np.exp(z)).astype(np.float32)  # softplus: positive, like GeM-pooled descriptors
        in_test = np.zeros(db_per_run, dtype=bool)
        for a in starts:
            in_test |= (s >= a) & (s < a + region)
        run_l += [np.full(db_per_run, r), np.full(int(in_test.sum()), r)]
        pos_l += [pos, pos[in_test]]
        q_l += [np.zeros(db_per_run, dtype=bool), np.ones(int(in_test.sum()), dtype=bool)]
        x_l += [x, x[in_test]]
    return np.concatenate(run_l), np.concatenate(pos_l), np.concatenate(q_l), np.concatenate(x_l)


def authors_evaluate(
    database_sets: list[dict], query_sets: list[dict], x_db: list[np.ndarray], x_q: list[np.ndarray]
) -> dict[str, Any]:
    """``evaluate_dataset`` + ``get_recall`` of MinkLoc++ ``eval/evaluate.py`` (embedding left out)."""

    def get_recall(m: int, n: int) -> tuple[np.ndarray, list[float], float]:
        database_output = x_db[m]
        queries_output = x_q[n]
        database_nbrs = KDTree(database_output)
        num_neighbors = 25
        recall = [0] * num_neighbors
        top1_similarity_score = []
        one_percent_retrieved = 0
        threshold = max(int(round(len(database_output) / 100.0)), 1)
        num_evaluated = 0
        for i in range(len(queries_output)):
            query_details = query_sets[n][i]
            true_neighbors = query_details[m]
            if len(true_neighbors) == 0:
                continue
            num_evaluated += 1
            distances, indices = database_nbrs.query(np.array([queries_output[i]]), k=num_neighbors)
            for j in range(len(indices[0])):
                if indices[0][j] in true_neighbors:
                    if j == 0:
                        similarity = np.dot(queries_output[i], database_output[indices[0][j]])
                        top1_similarity_score.append(similarity)
                    recall[j] += 1
                    break
            if len(list(set(indices[0][0:threshold]).intersection(set(true_neighbors)))) > 0:
                one_percent_retrieved += 1
        one_percent_recall = (one_percent_retrieved / float(num_evaluated)) * 100
        recall = (np.cumsum(recall) / float(num_evaluated)) * 100
        return recall, top1_similarity_score, one_percent_recall

    recall = np.zeros(25)
    count = 0
    similarity: list[float] = []
    one_percent_recall = []
    for i in range(len(query_sets)):
        for j in range(len(query_sets)):
            if i == j:
                continue
            pair_recall, pair_similarity, pair_opr = get_recall(i, j)
            recall += np.array(pair_recall)
            count += 1
            one_percent_recall.append(pair_opr)
            similarity.extend(pair_similarity)
    return {
        "ave_one_percent_recall": np.mean(one_percent_recall),
        "ave_recall": recall / count,
        "average_similarity": np.mean(similarity),
        "count": count,
    }


def timed(fn: Callable[[], Any], repeats: int) -> tuple[Any, list[float]]:
    """Run ``fn`` ``repeats`` times; return its last result and the wall times (s)."""
    times, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=23)
    ap.add_argument("--db-per-run", type=int, default=400)
    ap.add_argument("--dim", type=int, default=256)
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats of each implementation (median reported)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--quick", action="store_true", help="6 runs of 150 submaps, the reference timed once")
    ap.add_argument("--faiss-threads", type=int, default=0, help="OpenMP threads for faiss (0: its default)")
    ap.add_argument("--no-embedding", action="store_true", help="skip the embedding throughput part")
    ap.add_argument("--embedding-elements", type=int, default=192, help="elements embedded in each mode")
    args = ap.parse_args()
    if args.faiss_threads > 0:
        faiss.omp_set_num_threads(args.faiss_threads)
    if args.quick:
        args.runs, args.db_per_run, ref_repeats = 6, 150, 1
    else:
        ref_repeats = args.repeats
    load_before = os.getloadavg()

    runs, pos, is_q, x = make_set(args.runs, args.db_per_run, args.dim, args.seed)
    layouts, gt_times = timed(lambda: EvalLayout.from_positions(runs, pos, is_q, radius=25.0), args.repeats)
    layout = layouts

    # First call: includes flattening the ground truth per database run (cached on the layout after).
    t = time.perf_counter()
    evaluate(layout, x)
    first_call = time.perf_counter() - t
    ours, our_times = timed(lambda: evaluate(layout, x), args.repeats)

    # How many queries left the float32 fast path (untimed, counted through the re-ranking hook).
    counted = {"rows": 0}
    original = retrieval._rerank_exact

    def counting(*a: Any) -> np.ndarray:
        counted["rows"] += len(a[4])
        return original(*a)

    retrieval._rerank_exact = counting
    try:
        evaluate(layout, x)
    finally:
        retrieval._rerank_exact = original
    searched = sum(len(layout.database_truth(m).query_elements) for m in range(layout.num_runs))

    database_sets, query_sets = layout.to_pnv()
    x_db = [x[layout.database_elements(r)] for r in range(layout.num_runs)]
    x_q = [x[layout.query_elements(r)] for r in range(layout.num_runs)]
    ref, ref_times = timed(lambda: authors_evaluate(database_sets, query_sets, x_db, x_q), ref_repeats)

    identical = (
        ours.ar1 == ref["ave_recall"][0]
        and ours.ar1p == ref["ave_one_percent_recall"]
        and np.array_equal(ours.recall_at_n, ref["ave_recall"])
        and ours.num_pairs == ref["count"]
    )
    assert identical, {
        "ours": ours.to_dict(),
        "ref_ar1": ref["ave_recall"][0],
        "ref_ar1p": ref["ave_one_percent_recall"],
    }
    assert abs(ours.average_similarity - float(ref["average_similarity"])) <= 1e-5 * abs(ours.average_similarity)

    our_med, ref_med = statistics.median(our_times), statistics.median(ref_times)
    report = {
        "benchmark": "evaluation protocol (PointNetVLAD AR@1 / AR@1% / Recall@1..25)",
        "machine": {
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
            "python": platform.python_version(),
            "faiss_threads": faiss.omp_get_max_threads(),
            "loadavg_before": [round(v, 2) for v in load_before],
            "loadavg_after": [round(v, 2) for v in os.getloadavg()],
            "note": "shared machine: other jobs may be running; compare the two timings of this run only",
        },
        "set": {
            "runs": args.runs,
            "database_per_run": args.db_per_run,
            "queries_total": int(is_q.sum()),
            "elements": len(layout),
            "dim": args.dim,
            "pairs": ours.num_pairs,
            "evaluated_queries_over_pairs": ours.num_queries,
        },
        "identical_ar1_ar1p_recall_at_n": identical,
        "ar1": ours.ar1,
        "ar1p": ours.ar1p,
        "recall_at_n": [round(v, 6) for v in ours.recall_at_n.tolist()],
        "average_similarity": {
            "suite_float64": ours.average_similarity,
            "authors_float32": float(ref["average_similarity"]),
        },
        "ground_truth_s": {"median": round(statistics.median(gt_times), 4), "times": [round(v, 4) for v in gt_times]},
        "suite_evaluate_s": {
            "first_call": round(first_call, 4),
            "median": round(our_med, 4),
            "times": [round(v, 4) for v in our_times],
            "exact_rerank_query_rows": counted["rows"],
            "searched_query_rows": searched,
        },
        "authors_kdtree_s": {"median": round(ref_med, 4), "times": [round(v, 4) for v in ref_times]},
        "speedup_median": round(ref_med / our_med, 1),
    }
    if not args.no_embedding:
        report["embedding"] = embedding_throughput(args.embedding_elements)
    print(json.dumps(report))


def embedding_throughput(n: int) -> dict:
    """Elements per second embedded through the suite's evaluation loader at its batch size vs one
    element per batch, same elements, model in eval mode (data loading included)."""
    import time

    import torch
    from torch.utils.data import DataLoader, Subset

    from _suite import suite_config
    from minklocpp.tasks.common import build_datamodule, build_module

    cfg = suite_config("default")
    dm = build_datamodule(cfg)
    if not dm.benchmark.is_prepared():
        return {"skipped": "the synthetic benchmark is not prepared (run `python src/prepare.py` first)"}
    dm.setup()
    net = build_module(cfg).net.eval()
    loader = dm.eval_dataloader("test")
    subset = Subset(loader.dataset, range(min(n, len(loader.dataset))))
    out = {"elements": len(subset), "threads": torch.get_num_threads()}
    for name, bs in (("batched", dm.eval_batch_size), ("one_at_a_time", 1)):
        dl = DataLoader(subset, batch_size=bs, collate_fn=loader.collate_fn)
        with torch.no_grad():
            net(next(iter(dl)))  # warm-up
            t0 = time.perf_counter()
            for b in dl:
                net(b)
        dt = time.perf_counter() - t0
        out[name] = {
            "batch_size": bs,
            "elements_per_s": round(len(subset) / dt, 1),
            "ms_per_element": round(1000 * dt / len(subset), 2),
        }
    out["speedup"] = round(out["batched"]["elements_per_s"] / out["one_at_a_time"]["elements_per_s"], 2)
    return out


if __name__ == "__main__":
    main()
