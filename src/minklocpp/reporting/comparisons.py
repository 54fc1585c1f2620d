"""Run-level glue for the statistics: per-seed hits of a table cell, AR@1 summaries, paired comparisons.

`minklocpp.reporting.statistics` works on arrays; this module reads them from runs (``results.json``'s
``pair_top1`` of one descriptor, the seed from the run's config, the places of the test set from
`minklocpp.reporting.places`) for the tables and the claims.
"""

from __future__ import annotations

from collections.abc import Iterable

from minklocpp.reporting.places import places_of
from minklocpp.reporting.runs import Run
from minklocpp.reporting.statistics import Comparison, Hits, Summary, format_p, paired_t, summarize

PLACE_BOOTSTRAP = 1000  # replicates of the per-seed place bootstrap shown beside a claim (a diagnostic)


def hits_by_seed(runs: Iterable[Run], head: str) -> dict[int, Hits]:
    """seed -> per-query top-1 hits of descriptor ``head`` (one run per seed; ValueError otherwise)."""
    out: dict[int, Hits] = {}
    for r in runs:
        seed = int(r.seed) if r.seed is not None else 0
        if seed in out:
            raise ValueError(f"{r.path}: a second run with seed {seed} in the same table cell")
        if not r.results.get(head):
            raise ValueError(f"{r.path}/results.json: no '{head}' descriptor")
        out[seed] = Hits.from_result(r.results[head], where=f"{r.path}/results.json [{head}]")
    return out


def ar1_summary(runs: Iterable[Run], head: str) -> Summary:
    """AR@1 of descriptor ``head`` over the runs (seeds): mean, std, 95 % t-interval."""
    return summarize(r.results[head]["ar1"] for r in runs if r.results.get(head))


def compare(
    a: list[Run], a_head: str, b: list[Run] | Run, b_head: str, margin: float | None = None, n_boot: int = 0
) -> Comparison:
    """Paired comparison (`statistics.paired_t`) of descriptor ``a_head`` of runs ``a`` (seeds) with ``b_head``
    of runs ``b``, or of one training-free baseline run (deterministic: paired with every seed of ``a``), with
    the places of ``a``'s test set; ``margin``: the equivalence margin (AR@1 points)."""
    other = next(iter(hits_by_seed([b], b_head).values())) if isinstance(b, Run) else hits_by_seed(b, b_head)
    mine = hits_by_seed(a, a_head)
    places = places_of(a[0]) if a else None
    return paired_t(mine, other, places=places, margin=margin, n_boot=n_boot)


def comparison_cell(a: list[Run], a_head: str, b: list[Run] | Run, b_head: str) -> str:
    """'+3.1 [+0.4, +5.9], p = 0.012, 3/3, better' for a table, or '— (reason)' when the runs cannot be paired."""
    try:
        c = compare(a, a_head, b, b_head)
    except ValueError as e:
        reason = "no per-query hits" if "per-query" in str(e) else "cannot pair"
        return f"— ({reason})"
    if c.n_seeds < 2:
        return f"{c.diff:+.1f} (1 seed: no interval)"
    return f"{c.diff:+.1f} [{c.low:+.1f}, {c.high:+.1f}], {format_p(c.p_value)}, {c.same_sign}/{c.n_seeds} {c.verdict}"
