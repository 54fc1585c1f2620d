"""The places of the synthetic test set, from the generator's plan alone: they match the committed runs' evaluated
queries, a place holds about one visit per traversal, and a run they do not match gets None (each query its own
place)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from minklocpp.reporting.places import places_of
from minklocpp.reporting.runs import load_run

RUN = Path(__file__).resolve().parents[2] / "docs" / "results" / "modality" / "pp78_0"


def test_places_match_the_committed_runs_evaluated_queries():
    run = load_run(RUN)
    places = places_of(run)
    counts = run.results["fused"]["pair_num_queries"]
    assert {k: len(v) for k, v in places.items()} == {
        (m, n): c for m, row in enumerate(counts) for n, c in enumerate(row) if c
    }
    labels = np.concatenate(list(places.values()))
    assert len(labels) == run.results["fused"]["num_queries"] == 808 and len(np.unique(labels)) == 43


def test_a_place_holds_about_one_visit_of_each_traversal():
    """A place is a 20 m stretch of the route, the spacing of the evaluation submaps: a traversal visits it about
    once (twice only where its submaps straddle a stretch's ends, for a few queries), and most places all 5 times."""
    places = places_of(load_run(RUN))
    visits: dict[tuple[int, int], int] = {}  # (place, query run) -> queries of that run at that place
    for (m, n), labels in places.items():
        if m == (n + 1) % 5:  # each query run once (against the next run's database)
            for p in labels.tolist():
                visits[(p, n)] = visits.get((p, n), 0) + 1
    twice = sum(v - 1 for v in visits.values())
    assert sum(visits.values()) == 202 and twice <= 0.05 * 202, f"{twice} queries share a place with their own run"
    per_place = np.bincount([p for p, _ in visits], minlength=1)
    assert (per_place[per_place > 0] == 5).mean() > 0.6


def test_a_run_whose_queries_the_plan_does_not_give_has_no_places():
    run = load_run(RUN)
    other = copy.copy(run)
    other.results = copy.deepcopy(run.results)
    other.results["fused"]["pair_num_queries"][0][1] += 1
    assert places_of(other) is None
    no_generator = copy.copy(run)
    no_generator.config = copy.deepcopy(run.config)
    no_generator.config.data.generator = None
    assert places_of(no_generator) is None
