"""The places of a test set's queries: the clusters the paired statistics resample (`statistics.paired_t`).

A query of the PointNetVLAD protocol is one visit of a place; the 5 traversals of the synthetic town visit
each place of the test boxes once, and every visit is a query against the 4 other traversals' databases, so
the 808 query evaluations of the synthetic test set come from about 42 places and are not independent.

For the synthetic benchmark the places follow from the run's config alone, without the data on disk: the
generator's plan (`SyntheticTownGenerator.plan`: the recorded positions of every evaluation submap, no
geometry) gives the queries (the evaluation submaps inside the test squares, in the order of the prepared
query sets), their evaluated pairs (a true neighbour within ``eval_radius`` in the database run) and their
position along the route's centreline; a place is a ``eval_spacing_m`` (20 m) stretch of the centreline, the
spacing of the evaluation submaps, so a place holds one visit per traversal. Other benchmarks give None (each
query is then its own place).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping, Sequence

import numpy as np
from omegaconf import OmegaConf
from scipy.spatial import cKDTree

from minklocpp.data.benchmark.pnv import in_regions
from minklocpp.data.synthetic import SyntheticTownGenerator
from minklocpp.data.synthetic.town import route_polygon
from minklocpp.data.synthetic.trajectory import centreline
from minklocpp.reporting.runs import Run
from minklocpp.reporting.statistics import PairKey

GENERATOR = "SyntheticTownGenerator"


def synthetic_places(
    generator: Mapping, test_regions: Sequence[Sequence[float]] | None = None, eval_radius: float = 25.0
) -> dict[PairKey, np.ndarray]:
    """(database run m, query run n) -> (Q_mn,) int place of each evaluated query of run n against run m.

    Args:
        generator: the generator's config (``data.generator`` of a run, ``_target_`` ignored).
        test_regions: the test squares the benchmark was prepared with; None: the generator's.
        eval_radius: true-neighbour radius of the evaluation sets (metres).
    """
    key = json.dumps(
        {
            "generator": {k: v for k, v in generator.items() if k not in ("_target_", "workers")},
            "test": test_regions,
            "radius": float(eval_radius),
        },
        sort_keys=True,
    )
    return {k: v.copy() for k, v in _places(key).items()}


@functools.lru_cache(maxsize=8)
def _places(key: str) -> dict[PairKey, np.ndarray]:
    spec = json.loads(key)
    gen = SyntheticTownGenerator(**spec["generator"], workers=0)
    plans = gen.plan()
    test = spec["test"] if spec["test"] else gen.regions()["test_regions"]
    route, _, _ = route_polygon(gen.town)
    pts, _ = centreline(route, gen.trajectory.corner_radius_m, gen.trajectory.sample_m)
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    tree = cKDTree(pts)
    queries = [p.eval_pos[in_regions(p.eval_pos, test)] for p in plans]
    labels = []
    for q in queries:
        local = np.stack([q[:, 1] - gen.town.origin_easting, q[:, 0] - gen.town.origin_northing], axis=1)
        labels.append(np.floor(arc[tree.query(local)[1]] / gen.eval_spacing_m).astype(np.int64))
    out: dict[PairKey, np.ndarray] = {}
    for m, plan in enumerate(plans):
        db = cKDTree(plan.eval_pos)
        for n, q in enumerate(queries):
            if m == n or not len(q):
                continue
            evaluated = np.asarray([len(h) > 0 for h in db.query_ball_point(q, r=spec["radius"])], dtype=bool)
            if evaluated.any():
                out[(m, n)] = labels[n][evaluated]
    return out


def places_of(run: Run) -> dict[PairKey, np.ndarray] | None:
    """The places of the queries of ``run``'s test set, or None when they cannot be told: not the synthetic
    benchmark, or the plan's queries do not match the run's evaluated queries (``pair_num_queries``)."""
    gen = OmegaConf.select(run.config, "data.generator")
    if gen is None or not str(gen.get("_target_", "")).endswith(GENERATOR):
        return None
    try:
        generator = OmegaConf.to_container(gen, resolve=True)
        test = OmegaConf.select(run.config, "data.benchmark.benchmark.test_regions")
        test = OmegaConf.to_container(test, resolve=True) if test is not None else None
        radius = float(OmegaConf.select(run.config, "data.benchmark.benchmark.eval_radius", default=25.0))
        places = synthetic_places(generator, test, radius)
    except (TypeError, ValueError, KeyError) as e:  # an older or hand-edited config the generator refuses
        raise ValueError(f"{run.path}: cannot tell the places of its test set from data.generator: {e}") from None
    head = run.results.get(run.results.get("primary", "fused")) or {}
    counts = head.get("pair_num_queries")
    if counts is None:
        return None
    for m, row in enumerate(counts):
        for n, c in enumerate(row):
            if int(c or 0) != len(places.get((m, n), ())):
                return None
    return places
