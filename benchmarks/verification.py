"""Geometric verification on the descriptors an evaluation already wrote: the table of docs/verification.md without
running the network. Reads ``<eval run>/descriptors.npz`` and the dataset's evaluation pickles, verifies the top-k of
evenly spaced protocol pairs (the default ``eval/verify`` settings) and prints the table, then one JSON object.

    python benchmarks/verification.py logs/eval/runs/conditions_3d_s1 data/synthetic_seasons --pairs 100
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from minklocpp.data.formats import read_cloud_bin
from minklocpp.data.layout import EvalLayout
from minklocpp.data.synthetic.metric import GeneratedMetric
from minklocpp.data.tuples import load_evaluation_sets
from minklocpp.evaluation.verification import VerificationProtocol, verification_table
from minklocpp.reporting.statistics import one_sample_t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="an evaluation run directory holding descriptors.npz")
    ap.add_argument("root", type=Path, help="the generated dataset it evaluated (data.root)")
    ap.add_argument("--pairs", type=int, default=100, help="evenly spaced (query, database run) pairs")
    ap.add_argument("--ks", type=int, nargs="+", default=[1, 5, 25])
    ap.add_argument("--place-m", type=float, default=20.0, help="side of the squares that group queries into places")
    args = ap.parse_args()
    root = args.root
    layout = EvalLayout.from_pnv(
        *load_evaluation_sets(root / "oxford_evaluation_database.pickle", root / "oxford_evaluation_query.pickle")
    )
    with np.load(args.run / "descriptors.npz", allow_pickle=False) as z:
        key = {(str(r), bool(q)): i for i, (r, q) in enumerate(zip(z["rel_path"], z["is_query"]))}
        order = np.array([key[(str(r), bool(q))] for r, q in zip(layout.rel_path, layout.is_query)])
        desc = {h: z[h][order] for h in ("fused", "cloud", "image") if h in z.files}
    t = time.perf_counter()
    proto = VerificationProtocol(GeneratedMetric(str(root)), ks=args.ks, max_pairs=args.pairs)
    doc = proto(layout, desc, lambda e: read_cloud_bin(root / layout.rel_path[e], num_points=None))
    print(verification_table(doc))
    print(places_table(doc, layout, args.place_m))
    print(json.dumps({"run": str(args.run), "root": str(root), "seconds": round(time.perf_counter() - t, 1), **doc}))


def places_table(doc: dict, layout: EvalLayout, place_m: float) -> str:
    """The R@1 change of re-ranking clustered by place: a place is a ``place_m`` square of the query's position
    (the pairs of one place are not independent); per descriptor and k, the mean over places of the place's mean
    change in points, its 95 % interval and p (Student t over places, the suite's one_sample_t) beside the sign test
    over pairs. One trained run: the suite's seed rule (paired_t) gives no interval, so this is the test on these
    places with the seed held fixed."""
    pos = np.asarray(layout.position, dtype=np.float64)[np.asarray(doc["query_elements"], dtype=np.int64)]
    place = np.unique(np.floor(pos / float(place_m)).astype(np.int64), axis=0, return_inverse=True)[1].reshape(-1)
    lines = [f"R@1 change over places ({place_m:g} m squares, {place.max() + 1} places; t over places)"]
    for h, per in doc["heads"].items():
        for k, r in per.items():
            d = np.frombuffer(r["hits_after"].encode(), np.uint8).astype(np.int64) - np.frombuffer(
                r["hits_before"].encode(), np.uint8
            )
            per_place = [100.0 * float(d[place == p].astype(np.float64).mean()) for p in range(place.max() + 1)]
            c = one_sample_t(per_place)
            sign = "—" if r["sign_test_p"] is None else f"{r['sign_test_p']:.3g}"
            lines.append(
                f"{h:<8} k={k:<3} {c.diff:+.2f} points [{c.low:+.2f}, {c.high:+.2f}], p = {c.p_value:.3g}, "
                f"{c.verdict}; sign test over pairs p = {sign}"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
