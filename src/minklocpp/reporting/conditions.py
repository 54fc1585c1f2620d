"""The paper's Tab. VII (RobotCar Seasons) from run directories: per condition, the % of queries localised within
5 m and 10 degrees, and the three claims the paper draws from it as per-seed paired differences.

A run belongs here when its ``results.json`` holds ``conditions`` (``src/eval.py ... eval/protocol=conditions``,
or ``src/baseline.py ... eval/protocol=conditions``; :mod:`minklocpp.evaluation.conditions`). Its row is told from
the run itself: a training-free baseline by its name, a learned model by its primary descriptor (``image``: RGB,
``cloud``: 3D, ``fused``: RGB + 3D); its seed is the evaluated model's (recorded by the protocol from the training
run's config). Cells: mean ± std over seeds of the localised %, with Recall@1 (25 m) in brackets; beside each row
the paper's numbers of the row it stands for, and the oracle (the database entry nearest in position).

`tables_with_conditions` is the hook of ``src/report.py``: the other tables of the runs without a ``conditions``
result, then this table. `conditions_claims` gives the three claims' per-seed paired differences and
`comparison_of` their comparison under the round's rule (`minklocpp.reporting.statistics`: seeds x places);
`minklocpp.reporting.claims` turns them into verdicts (Holm over the three, family "Tab. VII").

**What a planned run is here** (`plan_state`; the plan's header comment says the same): the plan is
evaluation-only, its learned rows are another table's trained runs (``from:``), and its ``done`` lists are
recorded by ``src/plan.py`` when *that* table archives a training run, so they count trained runs. The verdicts
count **evaluated** runs instead: a planned run is a conditions run archived in this table's folder, of the
plan's dataset, whose row is an arm, whose model's seed is one of the arm's planned seeds and whose model came
from the arm's source table. A trained run not evaluated yet keeps its claims *pending* ("k of n planned runs
evaluated"); every other conditions run of the dataset is exploratory. An evaluation is *stale* when its source run
(among the runs given, e.g. ``docs/results/modality_converged``) now reports another checkpoint (it was trained
longer since): it does not count, and the run is listed to evaluate again.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from minklocpp.reporting.plans import Plan, find_plans
from minklocpp.reporting.rows import row_of
from minklocpp.reporting.runs import Run
from minklocpp.reporting.statistics import (
    NOT_RESOLVED,
    Comparison,
    Hits,
    PairKey,
    paired_t,
    table_t,
)

# The paper's Tab. VII: its columns (7 day conditions, 2 night ones) and rows (method -> sensor, values).
PAPER_DAY = ("dawn", "dusk", "overcast summer", "overcast winter", "rain", "snow", "sun")
PAPER_NIGHT = ("night", "night-rain")
PAPER_ROWS: dict[str, tuple[str, tuple[float | None, ...]]] = {
    "DenseVLAD": ("RGB", (92.5, 94.2, 92.0, 93.3, 96.9, 90.2, 80.2, 19.9, 25.5)),
    "NetVLAD": ("RGB", (82.6, 92.9, 95.2, 92.6, 96.0, 91.8, 86.7, 15.5, 16.4)),
    "LPD-Net": ("3D", (79.7, 79.9, 79.7, 73.8, None, None, 82.3, 77.3, 32.8)),
    "MinkLoc3D": ("3D", (89.2, 88.3, 90.3, 83.1, 66.3, 86.3, 87.4, 86.1, 58.0)),
    "MinkLoc++": ("3D+RGB", (93.6, 94.4, 96.3, 94.4, 79.1, 94.3, 88.0, 80.6, 59.1)),
}
# the paper's column each of the suite's conditions stands for (the synthetic "day" is sunny)
PAPER_COLUMN = {
    "dawn": "dawn",
    "dusk": "dusk",
    "overcast": "overcast summer",
    "rain": "rain",
    "snow": "snow",
    "day": "sun",
    "night": "night",
    "night_headlights": "night",
    "night_rain": "night-rain",
}
MODALITY_OF_HEAD = {"image": "RGB", "cloud": "3D", "fused": "RGB + 3D"}
SENSOR = {"RGB": "RGB", "3D": "3D", "RGB + 3D": "3D+RGB", "image": "RGB", "cloud": "3D", "fused": "3D+RGB"}
# the paper's row a suite row stands for: learned rows by modality, training-free ones by their descriptor
STANDS_FOR = {"3D": "MinkLoc3D", "RGB + 3D": "MinkLoc++", "image": "DenseVLAD / NetVLAD", "cloud": "LPD-Net"}
SENSOR_ORDER = ("RGB", "3D", "3D+RGB")
LEARNED_ORDER = ("RGB", "3D", "RGB + 3D")

# claim texts (a plan names them exactly so: docs/results/conditions/plan.yaml)
DAY_CLAIM = "in the day conditions but rain, RGB + 3D localises more queries than 3D only and than RGB only"
RAIN_CLAIM = "rain lowers the 3D descriptor's localised share against the other day conditions"
NIGHT_CLAIM = "at night, 3D only and RGB + 3D localise more queries than RGB only"
PAPER_CLAIMS = {
    DAY_CLAIM: "MinkLoc++ 93.6-96.3 (88.0 sun) vs MinkLoc3D 83.1-90.3 and DenseVLAD / NetVLAD 80.2-95.2; "
    "rain: 79.1 vs 96.9",
    RAIN_CLAIM: "MinkLoc3D rain 66.3 vs 83.1-90.3 in the other day conditions",
    NIGHT_CLAIM: "night: MinkLoc3D 86.1, MinkLoc++ 80.6 vs DenseVLAD 19.9, NetVLAD 15.5",
}
BEST, BEATS = "best", "beats"  # the rules of minklocpp.reporting.claims a claim's tests combine by
PLAN_TABLE = "conditions"  # the ``table`` of this table's plan (docs/results/conditions/plan.yaml)


# --------------------------------------------------------------------------- reading the runs


def is_conditions_run(run: Run) -> bool:
    """Whether the run's results hold a conditions protocol result."""
    return isinstance(run.results.get("conditions"), dict)


def _baseline(run: Run) -> str | None:
    b = run.results.get("baseline")
    return str(b.get("name")) if isinstance(b, dict) else None


def row_label(run: Run) -> str:
    """'RGB' | '3D' | 'RGB + 3D' for a learned model (by its primary descriptor), the baseline's name otherwise."""
    return _baseline(run) or MODALITY_OF_HEAD.get(run.results.get("primary", "fused"), str(run.results.get("primary")))


def head_of(run: Run) -> str:
    """The descriptor a row shows: the model's primary one (a baseline's only one)."""
    return str(run.results.get("primary") or next(iter(run.results["conditions"]["heads"])))


def seed_of(run: Run) -> int | None:
    """The evaluated model's seed (None for a training-free baseline or where the training run was not found)."""
    if _baseline(run):
        return None
    seed = (run.results["conditions"].get("model") or {}).get("seed")
    return int(seed) if seed is not None else None


def conditions_of(runs: Sequence[Run]) -> tuple[list[str], list[str]]:
    """(day conditions, night conditions) in the order of the runs' results (all runs must agree)."""
    day: list[str] = []
    night: list[str] = []
    for r in runs:
        for c, info in r.results["conditions"]["conditions"].items():
            target = night if info.get("group") == "night" else day
            if c not in day and c not in night:
                target.append(c)
    order = {c: i for i, c in enumerate(PAPER_COLUMN)}
    return sorted(day, key=lambda c: order.get(c, len(order))), sorted(night, key=lambda c: order.get(c, len(order)))


def _cell(values: Iterable[float | None], digits: int = 1) -> str:
    vals = [float(v) for v in values if v is not None and not math.isnan(float(v))]
    if not vals:
        return "—"
    if len(vals) == 1:
        return f"{vals[0]:.{digits}f}"
    return f"{np.mean(vals):.{digits}f} ± {np.std(vals, ddof=1):.{digits}f}"


def _md(header: list[str], rows: list[list[str]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(out + ["| " + " | ".join(r) + " |" for r in rows])


def _paper_cells(name: str, conditions: list[str]) -> list[str]:
    values = dict(zip(PAPER_DAY + PAPER_NIGHT, PAPER_ROWS[name][1]))
    cells = []
    for c in conditions:
        v = values.get(PAPER_COLUMN.get(c, ""))
        cells.append("—" if v is None else f"{v:.1f}")
    return cells


# --------------------------------------------------------------------------- the table


def _groups(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """Row label -> runs, by sensor as the paper orders its rows (RGB, 3D, 3D+RGB), each sensor's learned row first,
    then its training-free baselines by name."""
    groups: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        groups[row_label(r)].append(r)

    def order(label: str) -> tuple:
        sensor = SENSOR.get(head_of(groups[label][0]), "")
        rank = SENSOR_ORDER.index(sensor) if sensor in SENSOR_ORDER else len(SENSOR_ORDER)
        return (rank, label not in LEARNED_ORDER, label)

    return {k: groups[k] for k in sorted(groups, key=order)}


def _column_name(c: str) -> str:
    paper = PAPER_COLUMN.get(c)
    return c if paper is None or paper == c else f"{paper} ({c})"


def conditions_table(runs: Sequence[Run]) -> str:
    """Markdown: the Tab. VII of the runs with a conditions result (one table per dataset), '' when none; the
    other runs are the plan's source runs (`plan_state`)."""
    sources = [r for r in runs if not is_conditions_run(r)]
    runs = [r for r in runs if is_conditions_run(r)]
    if not runs:
        return ""
    parts = []
    for dataset in sorted({str(r.results.get("dataset", "")) for r in runs}):
        rs = [r for r in runs if str(r.results.get("dataset", "")) == dataset]
        plan = next((p for p in find_plans(rs) if p.table == PLAN_TABLE and p.dataset == dataset), None)
        text = "\n\n" + plan_text(plan_state(plan, rs, sources)) if plan else ""
        parts.append(_dataset_table(dataset, rs) + text)
    return "\n\n".join(parts)


# --------------------------------------------------------------------------- the plan: evaluated runs count


@dataclass(frozen=True)
class PlanState:
    """A conditions plan against the conditions runs of its folder (the module docstring's rule).

    Attributes:
        plan: the plan (``docs/results/conditions/plan.yaml``).
        planned: the planned runs evaluated and archived (one per arm and planned seed), the verdicts' runs.
        exploratory: the other learned conditions runs of the plan's dataset (in no verdict).
        evaluated: arm row -> its planned seeds evaluated here, in the plan's order.
        stale: evaluations of a planned run whose source run now reports another checkpoint (in no verdict).
    """

    plan: Plan
    planned: tuple[Run, ...]
    exploratory: tuple[Run, ...]
    evaluated: dict[str, tuple[int, ...]]
    stale: tuple[Run, ...] = ()

    @property
    def complete(self) -> bool:
        """Every arm has every planned seed evaluated here (the verdicts wait for it)."""
        return all(set(a.seeds) <= set(self.evaluated[a.row]) for a in self.plan.arms)

    @property
    def progress(self) -> str:
        """'5 of 15 planned runs evaluated'."""
        n = sum(len(a.seeds) for a in self.plan.arms)
        return f"{sum(len(v) for v in self.evaluated.values())} of {n} planned runs evaluated"

    @property
    def waiting(self) -> list[str]:
        """The planned runs trained (the arm's ``done``) but not evaluated here (or only on an older checkpoint:
        'RGB seed 2 (trained longer since its evaluation)')."""
        old = {(row_label(r), seed_of(r)) for r in self.stale}
        return [
            f"{a.row} seed {s}" + (" (trained longer since its evaluation)" if (a.row, s) in old else "")
            for a in self.plan.arms
            for s in a.done
            if s not in self.evaluated[a.row]
        ]

    @property
    def pending(self) -> str:
        """'' when complete, else 'pending: 5 of 15 planned runs evaluated; trained, not yet evaluated here: ...'."""
        if self.complete:
            return ""
        todo = self.waiting
        return f"pending: {self.progress}" + (f"; trained, not yet evaluated here: {', '.join(todo)}" if todo else "")


def _checkpoint(run: Run) -> str | None:
    """The checkpoint file the evaluated model was loaded from (its name: ``epoch058-val_ar1_91.94.ckpt``)."""
    ckpt = (run.results["conditions"].get("model") or {}).get("checkpoint")
    return Path(str(ckpt)).name if ckpt else None


def _source_checkpoints(plan: Plan, sources: Iterable[Run]) -> dict[tuple[str, int], str]:
    """(arm row, seed) -> the checkpoint file each arm's source run reports now (results.json ``checkpoint``)."""
    arms = {a.source: a for a in plan.arms if a.source}
    tables = {table for table, _ in arms}
    out: dict[tuple[str, int], str] = {}
    for r in sources:
        table = (r.config.get("ablation") or {}).get("table")
        if table not in tables or r.seed is None or not r.results.get("checkpoint"):
            continue
        arm = arms.get((table, row_of(table, r)))
        if arm is not None:
            out[(arm.row, int(r.seed))] = Path(str(r.results["checkpoint"])).name
    return out


def plan_state(plan: Plan, runs: Iterable[Run], sources: Iterable[Run] = ()) -> PlanState:
    """Which of ``runs`` (conditions runs) are the plan's planned runs (the module docstring's rule); ``sources``:
    the source tables' training runs, to tell a stale evaluation (none given: not checked).

    Raises:
        ValueError naming the plan file: two current evaluations of one arm and seed among the runs.
    """
    current = _source_checkpoints(plan, sources)
    held: dict[tuple[str, int], Run] = {}
    planned, exploratory, stale = [], [], []
    for r in runs:
        if not is_conditions_run(r) or _baseline(r) or str(r.results.get("dataset", "")) != plan.dataset:
            continue
        arm, seed = plan.arm(row_label(r)), seed_of(r)
        source = (r.results["conditions"].get("model") or {}).get("table")
        if arm is None or seed not in arm.seeds or (arm.source and source is not None and source != arm.source[0]):
            exploratory.append(r)
            continue
        if (arm.row, seed) in current and _checkpoint(r) != current[(arm.row, seed)]:
            stale.append(r)
            continue
        if (arm.row, seed) in held:
            first = held[(arm.row, seed)].path
            raise ValueError(
                f"{plan.path}: arm '{arm.row}' seed {seed} is evaluated twice ({first}, {r.path}); "
                "keep one evaluation per planned run"
            )
        held[(arm.row, seed)] = r
        planned.append(r)
    evaluated = {a.row: tuple(s for s in a.seeds if (a.row, s) in held) for a in plan.arms}
    return PlanState(plan, tuple(planned), tuple(exploratory), evaluated, tuple(stale))


def plan_text(state: PlanState) -> str:
    """Markdown: the plan's progress (evaluated runs, the verdicts' count; trained runs, the plan's done lists) and
    each claim's per-seed differences over the planned runs evaluated here (the verdicts: the claims table)."""
    plan = state.plan
    seeds = lambda xs: ", ".join(map(str, sorted(xs))) or "none"  # noqa: E731
    rows = "; ".join(
        f"{a.row}: trained {seeds(a.done)}, evaluated here {seeds(state.evaluated[a.row])}" for a in plan.arms
    )
    todo = state.waiting
    lines = [
        f"Plan: `{plan.path.name}` of this folder, {plan.budget}, planned seeds {seeds(plan.seeds)}: "
        f"{state.progress} (the verdicts count a planned run once it is evaluated on {plan.dataset} and "
        "archived here; its done lists count the trained runs, recorded by src/plan.py when the source table "
        f"archives one). {rows}."
        + (f" Trained, not yet evaluated here: {', '.join(todo)}." if todo else "")
        + (f" Exploratory (in no verdict): {len(state.exploratory)} runs." if state.exploratory else "")
        + " Per-seed differences in localised % over the planned runs evaluated here (the verdicts: the claims "
        "table, docs/results/claims.md"
        + (", pending until every planned run is evaluated" if not state.complete else "")
        + "):"
    ]
    for claim in conditions_claims(state.planned, dataset=plan.dataset):
        parts = [
            f"{t.label}: " + ", ".join(f"seed {s} {d:+.1f}" for s, d in sorted(t.per_seed.items())) for t in claim.tests
        ]
        tests = "; ".join(parts + [f"({m})" for m in claim.missing])
        lines.append(f"- {claim.text} (paper: {claim.paper}) — {tests}")
    return "\n".join(lines)


def _dataset_table(dataset: str, runs: list[Run]) -> str:
    day, night = conditions_of(runs)
    conds = day + night
    first = runs[0].results["conditions"]
    header = ["row", "sensor", "seeds", "stands for"] + [
        ("day: " if i == 0 else "") + _column_name(c) for i, c in enumerate(day)
    ]
    header += [("night: " if i == 0 else "") + _column_name(c) for i, c in enumerate(night)]
    rows: list[list[str]] = []
    groups = _groups(runs)
    sensor_of = {k: SENSOR.get(head_of(rs[0]), "") for k, rs in groups.items()}
    for sensor in SENSOR_ORDER + ("",):
        labels = [k for k in groups if sensor_of[k] == sensor or (not sensor and sensor_of[k] not in SENSOR_ORDER)]
        for label in labels:
            rs = groups[label]
            head = head_of(rs[0])
            seeds = sorted(s for s in (seed_of(r) for r in rs) if s is not None)
            cells = []
            for c in conds:
                res = [r.results["conditions"]["heads"].get(head_of(r), {}).get(c) or {} for r in rs]
                loc, rec = _cell(x.get("success") for x in res), _cell(x.get("recall_at_1") for x in res)
                cells.append("—" if loc == "—" else f"{loc} ({rec})")
            baseline = _baseline(rs[0]) is not None
            stands = STANDS_FOR.get(head if baseline else label, "—")
            rows.append(
                [
                    f"{'training-free ' if baseline else ''}{label}",
                    SENSOR.get(head, head),
                    ", ".join(map(str, seeds)) or "—",
                    stands,
                ]
                + cells
            )
        if labels and sensor:
            for paper, (paper_sensor, _) in PAPER_ROWS.items():
                if paper_sensor == sensor:
                    rows.append([f"paper: {paper}", sensor, "—", "—"] + _paper_cells(paper, conds))
    rows.append(["oracle (nearest in position)", "—", "—", "—"] + [_oracle(runs, c) for c in conds])
    rows.append(["queries", "—", "—", "—"] + [_count(runs, c) for c in conds])
    note = (
        f"Localised: the top-1 database match within {first['distance_m']:g} m and {first['angle_deg']:g}° of "
        f"the query ({first['poses']}), % of the condition's queries, mean ± std over seeds; in brackets "
        f"Recall@1 (top-1 within {first['recall_radius_m']:g} m). Database: the reference traversal "
        f"{first['reference']} ({first['database']} entries). Rows by sensor as in the paper; each learned row "
        "shows the model's own descriptor. paper: the paper's Tab. VII (RobotCar Seasons; its columns in the "
        "header, the suite's condition in brackets; the synthetic town has no overcast-winter traversal); stands "
        "for: the paper's row a suite row stands for. Oracle: the database entry nearest in position, scored by "
        "the same criterion, what a perfect descriptor reaches with this database's sampling."
    )
    return f"### Localisation per condition (paper Tab. VII) — {dataset}\n\n" + _md(header, rows) + "\n\n" + note


def _oracle(runs: list[Run], c: str) -> str:
    values = {
        round(float(v), 6)
        for r in runs
        if (v := (r.results["conditions"]["conditions"].get(c) or {}).get("oracle")) is not None
    }
    if not values:
        return "—"
    return f"{min(values):.1f}" if len(values) == 1 else f"{min(values):.1f}–{max(values):.1f} (databases differ)"


def _count(runs: list[Run], c: str) -> str:
    values = sorted({int((r.results["conditions"]["conditions"].get(c) or {}).get("num_queries", 0)) for r in runs})
    return "/".join(map(str, values))


def tables_with_conditions(runs: list[Run], report: Callable[[list[Run], list[Plan]], str]) -> str:
    """``src/report.py``'s tables: ``report`` (`minklocpp.reporting.report.report`) of the runs without a conditions
    result, with their plans but this table's (whose progress `plan_text` gives beside the table, counting evaluated
    runs), followed by the conditions table of those with one."""
    others = [r for r in runs if not is_conditions_run(r)]
    text = report(others, [p for p in find_plans(others) if p.table != PLAN_TABLE]) if others else ""
    table = conditions_table(runs)
    return text + ("\n" + table + "\n" if table else "")


# --------------------------------------------------------------------------- the claims' paired differences


@dataclass(frozen=True)
class PairedTest:
    """One test of a claim, per seed.

    Attributes:
        label: 'A − B' as the claims table prints it.
        a, b: seed -> `Hits` (pairs ``(0, k)``: the k-th condition of the test), for
            ``statistics.paired_t(a, b, places)``; ``b`` None for a test within one configuration.
        per_seed: seed -> the difference in points (A − B averaged over the test's conditions; for a test within
            a configuration, the place-matched difference of its two condition groups: ``table``'s row means).
        places: pair -> (Q,) place of each query (the reference trajectory's ``place_m`` stretches), or None.
        conditions: the conditions the test pools.
        table: for a test within a configuration, (S, P) the seeds x places table of the rule
            (`statistics.crossed_variance`), seeds in ascending order, the places both condition groups visit;
            None for a paired test (`paired_t` makes its own).
    """

    label: str
    a: dict[int, Hits]
    b: dict[int, Hits] | None
    per_seed: dict[int, float]
    places: dict[PairKey, np.ndarray] | None
    conditions: tuple[str, ...]
    table: np.ndarray | None = field(default=None, repr=False)


@dataclass(frozen=True)
class ConditionClaim:
    """A claim of Tab. VII: its text, the paper's numbers, how its tests combine (``best``: every test resolved
    positive, an intersection-union test; ``beats``: its one test), the tests, and why one is missing."""

    text: str
    paper: str
    rule: str
    tests: tuple[PairedTest, ...]
    missing: tuple[str, ...] = field(default_factory=tuple)


def _hits(run: Run, head: str, conds: Sequence[str], what: str = "hits") -> Hits:
    res = run.results["conditions"]["heads"].get(head)
    if res is None:
        raise ValueError(f"{run.path}/results.json: conditions result has no '{head}' descriptor")
    pairs = {}
    for k, c in enumerate(conds):
        bits = (res.get(c) or {}).get(what)
        if not bits:
            raise ValueError(f"{run.path}/results.json: no per-query hits of condition '{c}' for '{head}'")
        pairs[(0, k)] = np.frombuffer(bits.encode(), dtype=np.uint8) == ord("1")
    return Hits(pairs)


def _by_seed(runs: Iterable[Run], head: str, conds: Sequence[str]) -> dict[int, Hits]:
    out: dict[int, Hits] = {}
    for r in runs:
        s = seed_of(r)
        if s is None:
            raise ValueError(f"{r.path}: the evaluated model's seed is not recorded (conditions.model.seed)")
        if s in out:
            raise ValueError(f"{r.path}: a second run of seed {s} in the same row")
        out[s] = _hits(r, head, conds)
    return out


def _same_queries(a: Sequence[Run], b: Sequence[Run], conds: Sequence[str]) -> None:
    ref = [(a[0].results["conditions"]["conditions"][c]["queries"]) for c in conds]
    for r in list(a) + list(b):
        got = [(r.results["conditions"]["conditions"][c]["queries"]) for c in conds]
        if got != ref:
            raise ValueError(f"{r.path}: evaluated other queries than {a[0].path} (another dataset or database)")


def _places(run: Run, conds: Sequence[str]) -> dict[PairKey, np.ndarray]:
    return {
        (0, k): np.asarray(run.results["conditions"]["conditions"][c]["places"], dtype=np.int64)
        for k, c in enumerate(conds)
    }


def _paired(label: str, a: list[Run], b: list[Run], conds: Sequence[str]) -> PairedTest:
    _same_queries(a, b, conds)
    ha, hb = _by_seed(a, head_of(a[0]), conds), _by_seed(b, head_of(b[0]), conds)
    per_seed = {
        s: 100.0 * float(np.mean([ha[s].pairs[k].mean() - hb[s].pairs[k].mean() for k in ha[s].pairs]))
        for s in sorted(set(ha) & set(hb))
    }
    return PairedTest(label, ha, hb, per_seed, _places(a[0], conds), tuple(conds))


def _within(label: str, runs: list[Run], high: Sequence[str], low: Sequence[str]) -> PairedTest:
    """Per seed, place-matched: at each place both groups visit, the mean over the ``high`` conditions visiting it
    of their localised % there, minus the same of the ``low`` ones; the seed's difference is the mean over those
    places (one run per seed). The conditions are different visits, so no query pairs with another: the place is
    the unit that pairs them, and the seeds x places table goes to the rule as a paired test's does."""
    conds = list(high) + list(low)
    _same_queries(runs, runs, conds)
    hits = _by_seed(runs, head_of(runs[0]), conds)
    labels = _places(runs[0], conds)
    n = len(high)

    def visited(ks: range) -> set[int]:
        return set().union(*(set(labels[(0, k)].tolist()) for k in ks))

    common = sorted(visited(range(n)) & visited(range(n, len(conds))))
    if not common:
        raise ValueError(f"{runs[0].path}: conditions {list(high)} and {list(low)} visit no common place")
    seeds = sorted(hits)

    def group_rate(s: int, ks: range, place: int) -> float:
        """The mean over the conditions ``ks`` that visit ``place`` of their hit rate there (seed ``s``)."""
        return float(
            np.mean(
                [hits[s].pairs[(0, k)][labels[(0, k)] == place].mean() for k in ks if np.any(labels[(0, k)] == place)]
            )
        )

    table = np.array(
        [[100.0 * (group_rate(s, range(n), p) - group_rate(s, range(n, len(conds)), p)) for p in common] for s in seeds]
    )
    per_seed = {s: float(table[i].mean()) for i, s in enumerate(seeds)}
    return PairedTest(label, hits, None, per_seed, labels, tuple(conds), table)


def comparison_of(test: PairedTest, n_boot: int = 0) -> Comparison:
    """The round's rule on one test (docs/statistics.md): `statistics.paired_t` of a paired test (seeds x places,
    ``n_boot`` replicates of the per-seed place bootstrap), the same interval from the seeds x places table of a
    test within a configuration (no place bootstrap there)."""
    if test.b is not None:
        if isinstance(test.b, dict) and not set(test.a) & set(test.b):
            # a plan in progress whose rows hold different seeds so far (e.g. one re-evaluated after training
            # longer): nothing to pair yet, so no interval; the claim stays pending
            return Comparison(math.nan, math.nan, math.nan, math.nan, 0, NOT_RESOLVED, (), places_known=True)
        return paired_t(test.a, test.b, places=test.places, n_boot=n_boot)
    return table_t(np.asarray(test.table, dtype=np.float64))


def conditions_claims(
    runs: Sequence[Run], seeds: Iterable[int] | None = None, dataset: str | None = None
) -> list[ConditionClaim]:
    """The three claims of Tab. VII from the learned conditions runs of one dataset (``dataset``: default the only
    one), on the planned ``seeds`` only when given (a plan's). A claim whose rows are not all run lists what is
    missing (``missing``: it cannot be decided) beside the tests its present rows allow.

    1. day but rain: RGB + 3D − RGB and RGB + 3D − 3D over the day conditions other than rain (paired per query);
    2. rain: the 3D row's localised % over the other day conditions minus its rain %, matched by place (`_within`);
    3. night: 3D − RGB and RGB + 3D − RGB over the night conditions (paired per query).
    """
    learned = [r for r in runs if is_conditions_run(r) and not _baseline(r)]
    datasets = sorted({str(r.results.get("dataset", "")) for r in learned})
    if dataset is None and len(datasets) > 1:
        raise ValueError(f"conditions runs of several datasets {datasets}: name one")
    if dataset is not None:
        learned = [r for r in learned if str(r.results.get("dataset", "")) == dataset]
    if seeds is not None:
        keep = set(seeds)
        learned = [r for r in learned if seed_of(r) in keep]
    rows: dict[str, list[Run]] = defaultdict(list)
    for r in learned:
        rows[row_label(r)].append(r)
    day, night = conditions_of(learned) if learned else ([], [])
    day_dry = [c for c in day if c != "rain"]

    def paired(a: str, b: str, conds: Sequence[str]) -> list[PairedTest]:
        return [_paired(f"{a} − {b}", rows[a], rows[b], conds)] if rows.get(a) and rows.get(b) and conds else []

    def missing(labels: Sequence[str], conds: Sequence[str]) -> tuple[str, ...]:
        absent = tuple(f"no {lab} runs" for lab in labels if not rows.get(lab))
        return absent or (("no such conditions",) if not conds else ())

    rain_ok = "rain" in day and bool(day_dry) and bool(rows.get("3D"))
    rain = [_within("3D: other day conditions − rain", rows["3D"], day_dry, ["rain"])] if rain_ok else []
    claims = [
        (
            DAY_CLAIM,
            BEST,
            paired("RGB + 3D", "RGB", day_dry) + paired("RGB + 3D", "3D", day_dry),
            missing(("RGB + 3D", "RGB", "3D"), day_dry),
        ),
        (RAIN_CLAIM, BEATS, rain, missing(("3D",), day_dry if "rain" in day else ())),
        (
            NIGHT_CLAIM,
            BEST,
            paired("3D", "RGB", night) + paired("RGB + 3D", "RGB", night),
            missing(("3D", "RGB + 3D", "RGB"), night),
        ),
    ]
    return [ConditionClaim(text, PAPER_CLAIMS[text], rule, tuple(tests), miss) for text, rule, tests, miss in claims]
