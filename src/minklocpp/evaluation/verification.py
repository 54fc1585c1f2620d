"""Geometric verification scored by the protocol's rules (``eval/verify=default``): retrieval proposes the top-k,
the verifier registers each candidate and re-ranks them, and the answer is a metric pose.

Queries and pairs are the PointNetVLAD protocol's: every query of run n with at least one true neighbour in the
database of run m != n (``EvalLayout.database_truth``), pooled over all (n, m), optionally thinned to ``max_pairs``
evenly spaced ones (the same pairs for every descriptor and k). Per descriptor and k:

* Recall@1 before (the descriptor's top-1 is a true neighbour) and after re-ranking the top-k, same pairs;
* ``verified``: the share of pairs with a verified candidate (a pose); ``success``: of the verified answers whose
  candidate is a true neighbour, the share whose pose lies within ``success_m`` and ``success_deg`` of the query's
  true pose, with the median translation and rotation errors; ``wrong_confident``: the share of all verified answers
  with a pose outside those bounds (what must stay near 0);
* ``ms_per_query``: CPU time of the query's preparation plus the registrations of its k candidates (one thread;
  the database side is prepared once per element, as an index would store it, and not counted; a candidate that
  cannot change the answer is not registered: :func:`~minklocpp.verification.verify_candidates`).

The pose of an element comes from the metric source (:mod:`minklocpp.data.metric`); the registrations of the
largest k are computed once and reused for the smaller ones (the top-k is a prefix of the top-K).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from minklocpp.data.layout import EvalLayout
from minklocpp.data.metric import SubmapMetric
from minklocpp.evaluation.retrieval import retrieve
from minklocpp.verification import PreparedCloud, Verification, Verifier, answer, verify_candidates
from minklocpp.verification.se3 import pose_error, world_pose


@dataclass
class VerificationProtocol:
    """Verification and re-ranking of the top-k (module docstring).

    Attributes:
        metric: gives each element its :class:`~minklocpp.data.metric.SubmapMetric` (``metric(layout)``).
        verifier: the registration and its acceptance checks.
        ks: the retrieval depths verified; distance_weight, max_distance_ratio: of
            :func:`~minklocpp.verification.answer`.
        success_m, success_deg: a pose is right within these bounds of the query's true pose.
        max_pairs: evenly spaced (query, database run) pairs kept (None: all).
        heads: descriptors scored (None: every one given).
        loop_closure_k: earlier frames verified per query in the loop-closure evaluation (``eval.loop_closure``,
            :func:`~minklocpp.evaluation.loop_closure.verified_loop_closure`).
    """

    metric: object
    verifier: Verifier = field(default_factory=Verifier)
    ks: Sequence[int] = (1, 5, 25)
    distance_weight: float = 1.0
    max_distance_ratio: float = 1.3
    success_m: float = 2.0
    success_deg: float = 5.0
    max_pairs: int | None = 300
    heads: Sequence[str] | None = None
    loop_closure_k: int = 5

    def __post_init__(self) -> None:
        self.ks = sorted({int(k) for k in self.ks})
        if not self.ks or self.ks[0] < 1:
            raise ValueError(f"eval.verify.ks must be positive retrieval depths, got {list(self.ks)}")
        if self.max_pairs is not None and int(self.max_pairs) < 1:
            raise ValueError(f"eval.verify.max_pairs must be >= 1 or null, got {self.max_pairs}")
        if not (self.success_m > 0 and self.success_deg > 0):
            raise ValueError("eval.verify.success_m and success_deg must be > 0")
        if int(self.loop_closure_k) < 1:
            raise ValueError(f"eval.verify.loop_closure_k must be >= 1, got {self.loop_closure_k}")

    def pair_verifier(
        self, layout: EvalLayout, cloud_of: Callable[[int], np.ndarray]
    ) -> Callable[[int, int], Verification]:
        """``verify(query element, candidate element)`` over ``layout`` (``cloud_of(element)``: its normalised
        (P, 3) cloud): each element's cloud is prepared once, whatever role it plays, and each pair registered once."""
        metric = self.metric.metric(layout)
        prepared: dict[int, PreparedCloud | None] = {}
        done: dict[tuple[int, int], Verification] = {}

        def prep(e: int) -> PreparedCloud | None:
            if e not in prepared:
                prepared[e] = None if metric[e] is None else self.verifier.prepare(metric[e].to_metric(cloud_of(e)))
            return prepared[e]

        def verify(query: int, candidate: int) -> Verification:
            if (query, candidate) not in done:
                done[(query, candidate)] = self.verifier.verify(prep(query), prep(candidate))
            return done[(query, candidate)]

        return verify

    def pairs(self, layout: EvalLayout) -> list[tuple[int, int, np.ndarray]]:
        """(database run, query row in its truth, element id) triples, thinned to ``max_pairs``."""
        out = []
        for m in range(layout.num_runs):
            if layout.num_db(m) == 0:
                continue
            truth = layout.database_truth(m)
            out += [(m, row, int(e)) for row, e in enumerate(truth.query_elements)]
        if self.max_pairs is not None and len(out) > int(self.max_pairs):
            keep = np.unique(np.linspace(0, len(out) - 1, int(self.max_pairs)).round().astype(int))
            out = [out[i] for i in keep]
        return out

    def __call__(
        self, layout: EvalLayout, descriptors: dict[str, np.ndarray], cloud_of: Callable[[int], np.ndarray]
    ) -> dict:
        """Score ``descriptors`` (name -> (N, D), element order of ``layout``); ``cloud_of(element)`` gives an
        element's normalised (P, 3) cloud. Returns the ``verify`` key of results.json."""
        metric = self.metric.metric(layout)
        heads = [h for h in (self.heads or descriptors) if h in descriptors]
        pairs = self.pairs(layout)
        prepared: dict[int, PreparedCloud | None] = {}
        prep_s: dict[int, float] = {}

        def prep(e: int, query: bool) -> PreparedCloud | None:
            if e not in prepared:
                m = metric[e]
                cloud = None if m is None else m.to_metric(cloud_of(e))
                t = time.process_time()
                how = self.verifier.prepare_query if query else self.verifier.prepare_candidate
                prepared[e] = None if cloud is None else how(cloud)
                prep_s[e] = time.process_time() - t
            return prepared[e]

        kmax = self.ks[-1]
        out: dict = {
            "pairs": len(pairs),
            # per pair (the order of the per-k hit strings): the query element and the database run
            "query_elements": [int(e) for _, _, e in pairs],
            "database_runs": [int(m) for m, _, _ in pairs],
            "ks": list(self.ks),
            "success_m": self.success_m,
            "success_deg": self.success_deg,
            "distance_weight": self.distance_weight,
            "nominal_scale": any(m is not None and m.nominal for m in metric),
            "heads": {},
        }
        cache: dict[tuple[int, int], Verification] = {}
        for h in heads:
            desc = np.asarray(descriptors[h], dtype=np.float64)
            rows = _Rows()
            for m in sorted({p[0] for p in pairs}):
                truth = layout.database_truth(m)
                db_el = truth.db_elements
                sel = [(row, e) for mm, row, e in pairs if mm == m]
                q_rows = np.array([r for r, _ in sel], dtype=np.int64)
                k = min(kmax, len(db_el))
                ranks, hits = retrieve(desc[db_el], desc[truth.query_elements], k, truth.truth_keys)
                ranks, hits = ranks[q_rows], hits[q_rows]
                for (row, e), rk, ht in zip(sel, ranks, hits):
                    qp = prep(e, True)
                    cands = [int(db_el[i]) for i in rk]
                    dist = np.linalg.norm(desc[cands] - desc[e][None], axis=1)

                    def one(i: int, e: int = e, qp: PreparedCloud | None = qp, cands: list = cands) -> Verification:
                        key = (e, cands[i])
                        if key not in cache:
                            cache[key] = self.verifier.verify(qp, prep(cands[i], False))
                        return cache[key]

                    ver = verify_candidates(one, dist, self.distance_weight, self.max_distance_ratio)
                    rows.add(self, metric, e, cands, dist, ver, ht, prep_s[e])
            out["heads"][h] = rows.summary(self)
        return out


@dataclass
class _Rows:
    """Per-k accumulators of one descriptor."""

    per_k: dict = field(default_factory=dict)

    def add(
        self,
        proto: VerificationProtocol,
        metric: list[SubmapMetric | None],
        e: int,
        cands: list[int],
        dist: np.ndarray,
        ver: list[Verification],
        hits: np.ndarray,
        query_s: float,
    ) -> None:
        truth_pose = None if metric[e] is None else world_pose(metric[e].northing, metric[e].easting, metric[e].heading)
        for k in proto.ks:
            kk = min(k, len(cands))
            poses = [
                None if metric[c] is None else world_pose(metric[c].northing, metric[c].easting, metric[c].heading)
                for c in cands[:kk]
            ]
            ans = answer(poses, ver[:kk], dist[:kk], proto.distance_weight, proto.max_distance_ratio)
            r = self.per_k.setdefault(
                k, {"before": [], "after": [], "verified": [], "true": [], "err_t": [], "err_r": [], "seconds": []}
            )
            r["before"].append(bool(hits[0]))
            r["after"].append(bool(hits[int(ans.order[0])]))
            r["seconds"].append(query_s + sum(v.seconds for v in ver[:kk]))
            r["verified"].append(ans.verified)
            if ans.verified and truth_pose is not None:
                et, er = pose_error(ans.pose, truth_pose)
                r["true"].append(bool(hits[ans.candidate]))
                r["err_t"].append(et)
                r["err_r"].append(er)

    def summary(self, proto: VerificationProtocol) -> dict:
        out = {}
        for k, r in self.per_k.items():
            true = np.asarray(r["true"], dtype=bool)
            et, er = np.asarray(r["err_t"]), np.asarray(r["err_r"])
            ok = (et <= proto.success_m) & (er <= proto.success_deg)
            pct = lambda x: None if len(x) == 0 else float(100.0 * np.mean(x))  # noqa: E731
            med = lambda x: None if len(x) == 0 else float(np.median(x))  # noqa: E731
            out[str(k)] = {
                "queries": len(r["before"]),
                "recall_at_1_before": pct(r["before"]),
                "recall_at_1_after": pct(r["after"]),
                "verified": pct(r["verified"]),
                "verified_true": int(true.sum()),
                "success": pct(ok[true]),
                "median_translation_m": med(et[true]),
                "median_rotation_deg": med(er[true]),
                "wrong_confident": pct(~ok) if len(ok) else None,
                "ms_per_query": 1000.0 * float(np.mean(r["seconds"])),
                "sign_test_p": _sign_test(r["before"], r["after"]),
                "paired_changes": {
                    "gained": int(np.sum(~np.asarray(r["before"]) & np.asarray(r["after"]))),
                    "lost": int(np.sum(np.asarray(r["before"]) & ~np.asarray(r["after"]))),
                },
                # top-1 hit per pair (query_elements' order), before / after: for paired statistics over places
                "hits_before": "".join("1" if b else "0" for b in r["before"]),
                "hits_after": "".join("1" if a else "0" for a in r["after"]),
            }
        return out


def verification_table(doc: dict) -> str:
    """Text table: per descriptor and k, Recall@1 before / after, verified, success, errors, time."""
    lines = [
        f"verification ({doc['pairs']} query/database pairs; success = pose within {doc['success_m']:g} m and "
        f"{doc['success_deg']:g} deg, of the verified true revisits"
        + ("; NOMINAL scale: no metric frame" if doc.get("nominal_scale") else "")
        + ")",
        f"{'descriptor':<11}{'k':>4}{'R@1 before':>11}{'after':>7}{'+/-':>8}{'verified':>9}{'success':>8}"
        f"{'med m':>7}{'med deg':>8}{'wrong':>6}{'ms/query':>9}",
    ]
    f = lambda x, p=1: "—" if x is None else f"{x:.{p}f}"  # noqa: E731
    for h, per in doc["heads"].items():
        for k, r in per.items():
            ch = r["paired_changes"]
            lines.append(
                f"{h:<11}{k:>4}{f(r['recall_at_1_before']):>11}{f(r['recall_at_1_after']):>7}"
                f"{'+' + str(ch['gained']) + '/-' + str(ch['lost']):>8}{f(r['verified']):>9}{f(r['success']):>8}"
                f"{f(r['median_translation_m'], 2):>7}{f(r['median_rotation_deg'], 2):>8}"
                f"{f(r['wrong_confident']):>6}{f(r['ms_per_query'], 0):>9}"
            )
    return "\n".join(lines)


def _sign_test(before: list[bool], after: list[bool]) -> float | None:
    """Two-sided exact sign test of the paired changes (queries gained vs lost by re-ranking); None if none changed."""
    from scipy.stats import binomtest

    b, a = np.asarray(before, dtype=bool), np.asarray(after, dtype=bool)
    gained, lost = int(np.sum(~b & a)), int(np.sum(b & ~a))
    return None if gained + lost == 0 else float(binomtest(gained, gained + lost, 0.5).pvalue)
