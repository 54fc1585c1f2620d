"""Where truncated Smooth-AP's gradient comes from at the start of training.

For the first training batches of the MinkLoc3Dv2 recipe at the claims tables' budget (`+sweep=claims_recipes`:
batch 128, the CPU default's input at 1024 points, weights drawn with seed 0), it reports the descriptor
distances and, for several temperatures tau, the share of (anchor, selected positive, negative) terms whose
sigmoid sigma((s_j - s_i) / tau) is in its active band (slope above 1 % of its maximum: |s_j - s_i| < ~9.2 tau),
the share of negatives ranked above a selected positive, and the loss. The loss and its gradient are carried by
the terms in the band only, so a tau far below the distances' scale leaves most of the batch without gradient.
With ``--normalize`` the descriptors are L2-normalised (``model.normalize_descriptors=true``, as
``+sweep=claims_recipes`` trains them since the raw-descriptor recipe did not learn at that budget). Prints one
JSON object.

    OMP_NUM_THREADS=1 python benchmarks/investigations/smoothap_band.py \
        [--taus 0.01 0.1 1.0] [--batches 3] [--normalize]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys

import torch

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "src"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from _suite import prepared_suite, suite_config  # noqa: E402

from minklocpp.losses.smoothap import TruncatedSmoothAPHead, select_positives  # noqa: E402

RECIPE = [
    "experiment=minkloc3dv2",
    "data.loader.batch_size=128",
    "module.batch_split_size=32",
    "data.loader.max_points=1024",
]
BAND = 0.01 * 0.25  # 1 % of the sigmoid's largest slope, sigma'(0) = 1/4


def band_statistics(
    embeddings: torch.Tensor, positives: torch.Tensor, negatives: torch.Tensor, tau: float, k: int
) -> dict:
    """embeddings (B, D), masks (B, B) bool -> the band share, the share of negatives above a selected positive
    and the loss, over the anchors with a positive and their k most similar positives (as the loss selects them)."""
    sim = -torch.cdist(embeddings, embeddings)
    anchors = positives.any(dim=1)
    top, valid = select_positives(sim, positives, k)  # (B, k): the positives the loss ranks
    valid = valid & anchors.unsqueeze(1)
    diff = sim.unsqueeze(1) - sim.gather(1, top).unsqueeze(2)  # (B, k, B): s_j - s_i
    terms = valid.unsqueeze(2) & negatives.unsqueeze(1)  # (anchor, selected positive, negative)
    sig = torch.sigmoid(diff / tau)
    n = int(terms.sum())
    loss = TruncatedSmoothAPHead(tau=tau, positives_per_query=k)(embeddings, positives, negatives).loss
    return {
        "in_band": float(((sig * (1 - sig) > BAND) & terms).sum()) / n,
        "negative_above_positive": float(((diff > 0) & terms).sum()) / n,
        "loss": float(loss),
        "terms": n,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--taus", type=float, nargs="+", default=[0.01, 0.1, 1.0])
    ap.add_argument("--batches", type=int, default=3)
    ap.add_argument("--normalize", action="store_true", help="unit descriptors (model.normalize_descriptors=true)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    recipe = RECIPE + (["model.normalize_descriptors=true"] if args.normalize else [])
    cfg = suite_config("default", recipe)
    dm, module = prepared_suite(cfg)
    k = int(cfg.loss.positives_per_query)
    per_tau: dict[float, list[dict]] = {t: [] for t in args.taus}
    norms, pos_d, neg_d, positives_per_anchor = [], [], [], []
    with torch.no_grad():
        for i, batch in enumerate(dm.train_dataloader()):
            if i >= args.batches:
                break
            e = module.net(batch).as_dict()["cloud"]
            p, n = batch.positives_mask.bool(), batch.negatives_mask.bool()
            d = torch.cdist(e, e)
            norms.append(float(e.norm(dim=1).mean()))
            pos_d.append(float(d[p].mean()))
            neg_d.append(float(d[n].mean()))
            positives_per_anchor.append(float(p.sum(dim=1)[p.any(dim=1)].float().mean()))
            for t in args.taus:
                per_tau[t].append(band_statistics(e, p, n, t, k))
    med = statistics.median
    print(
        json.dumps(
            {
                "benchmark": "smoothap_band",
                "recipe": recipe,
                "batches": len(norms),
                "batch_size": int(cfg.data.loader.batch_size),
                "positives_per_query": k,
                "descriptor_norm": round(med(norms), 2),
                "positive_distance": round(med(pos_d), 2),
                "negative_distance": round(med(neg_d), 2),
                "positives_per_anchor": round(med(positives_per_anchor), 2),
                "per_tau": {
                    str(t): {
                        key: round(med(s[key] for s in v), 4) for key in ("in_band", "negative_above_positive", "loss")
                    }
                    for t, v in per_tau.items()
                },
                "note": "medians over the batches; in_band: share of (anchor, selected positive, negative) terms "
                "whose sigmoid slope exceeds 1 % of its maximum",
            }
        )
    )


if __name__ == "__main__":
    main()
