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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="an evaluation run directory holding descriptors.npz")
    ap.add_argument("root", type=Path, help="the generated dataset it evaluated (data.root)")
    ap.add_argument("--pairs", type=int, default=100, help="evenly spaced (query, database run) pairs")
    ap.add_argument("--ks", type=int, nargs="+", default=[1, 5, 25])
    args = ap.parse_args()
    root = args.root
    layout = EvalLayout.from_pnv(*load_evaluation_sets(root / "oxford_evaluation_database.pickle",
                                                       root / "oxford_evaluation_query.pickle"))
    with np.load(args.run / "descriptors.npz", allow_pickle=False) as z:
        key = {(str(r), bool(q)): i for i, (r, q) in enumerate(zip(z["rel_path"], z["is_query"]))}
        order = np.array([key[(str(r), bool(q))] for r, q in zip(layout.rel_path, layout.is_query)])
        desc = {h: z[h][order] for h in ("fused", "cloud", "image") if h in z.files}
    t = time.perf_counter()
    proto = VerificationProtocol(GeneratedMetric(str(root)), ks=args.ks, max_pairs=args.pairs)
    doc = proto(layout, desc, lambda e: read_cloud_bin(root / layout.rel_path[e], num_points=None))
    print(verification_table(doc))
    print(json.dumps({"run": str(args.run), "root": str(root), "seconds": round(time.perf_counter() - t, 1), **doc}))


if __name__ == "__main__":
    main()
