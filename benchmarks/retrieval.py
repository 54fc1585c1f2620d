"""Retrieval at scale with the suite's place index: query latency and recall against exact search for
databases of 10^3 .. 10^6 descriptors, exact vs approximate (IVF, HNSW), in one run. Prints one JSON object.

Descriptors are synthetic but place-like: 256-d, one latent vector per place plus per-visit noise, so
nearest-neighbour structure resembles a real map (several visits per place, confusable places).

    python benchmarks/retrieval.py                 # sizes 1e3, 1e4, 1e5, 1e6 (a few minutes on 2 cores)
    python benchmarks/retrieval.py --sizes 1000 10000 --queries 500
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import faiss
import numpy as np

from minklocpp.localization.index import ExactIndex, HNSWIndex, IVFIndex, PlaceIndex


def place_like(n: int, dim: int, rng: np.random.Generator, visits: int = 5) -> np.ndarray:
    """(n, dim) float32: n / visits places, each seen ``visits`` times with noise."""
    places = rng.standard_normal((max(n // visits, 1), dim), dtype=np.float32)
    ids = rng.integers(0, places.shape[0], n)
    return places[ids] + 0.35 * rng.standard_normal((n, dim), dtype=np.float32)


def measure(index: PlaceIndex, queries: np.ndarray, k: int) -> dict:
    t0 = time.perf_counter()
    _, ids = index.search("fused", queries, k)
    batch_s = time.perf_counter() - t0
    single = []
    for q in queries[:100]:
        t = time.perf_counter()
        index.search("fused", q[None], k)
        single.append(time.perf_counter() - t)
    return {
        "ids": ids,
        "batch_ms_per_query": round(1000 * batch_s / len(queries), 4),
        "single_query_ms": round(1000 * statistics.median(single), 4),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1_000, 10_000, 100_000, 1_000_000])
    ap.add_argument("--dim", type=int, default=256)
    ap.add_argument("--queries", type=int, default=1000)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out = {
        "benchmark": "retrieval",
        "faiss_threads": faiss.omp_get_max_threads(),
        "dim": args.dim,
        "queries": args.queries,
        "k": args.k,
        "sizes": {},
    }
    for n in args.sizes:
        db = place_like(n, args.dim, rng)
        # queries: revisits of database places
        queries = db[rng.integers(0, n, args.queries)] + 0.35 * rng.standard_normal(
            (args.queries, args.dim), dtype=np.float32
        )
        pos, runs, rel = np.zeros((n, 2)), np.zeros(n, dtype=int), np.arange(n)
        row: dict = {}
        exact_ids = None
        kinds = (
            ("exact", ExactIndex()),
            ("ivf", IVFIndex(nlist=int(4 * np.sqrt(n)), nprobe=16)),
            ("hnsw", HNSWIndex(m=32, ef_construction=80, ef_search=64)),
        )
        for name, kind in kinds:
            t0 = time.perf_counter()
            index = PlaceIndex.build({"fused": db}, pos, runs, rel, kind)
            build_s = time.perf_counter() - t0
            m = measure(index, queries, args.k)
            ids = m.pop("ids")
            if exact_ids is None:
                exact_ids = ids
            top1 = float(np.mean(ids[:, 0] == exact_ids[:, 0]))
            recall_k = float(np.mean([len(set(a) & set(b)) / args.k for a, b in zip(ids, exact_ids)]))
            row[name] = {
                "build_s": round(build_s, 3),
                **m,
                "top1_agreement_with_exact": round(top1, 4),
                f"recall@{args.k}_vs_exact": round(recall_k, 4),
                "params": kind.describe(),
            }
        for name in ("ivf", "hnsw"):
            row[name]["speedup_vs_exact_batch"] = round(
                row["exact"]["batch_ms_per_query"] / max(row[name]["batch_ms_per_query"], 1e-9), 2
            )
        out["sizes"][str(n)] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()
