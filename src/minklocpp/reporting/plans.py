"""Plans before the runs: which runs a table's verdicts are computed over (``docs/results/<table>/plan.yaml``).

A plan names a claims table (``table``: the runs' ``ablation.table``; ``dataset``: their ``data.name``), its
budget (``budget``: the label the claims table prints; ``preset``; ``epochs``: the ``trainer.max_epochs``
every planned run must have, or null), the planned ``seeds``, the arms (each a row of the table as the report
labels it, ``row``; the command-line ``overrides`` that train it; optional ``seeds`` of its own;
``descriptive: true`` for a row in no claim; ``from: {table, row}`` for a row whose runs are another planned
table's arm, trained once for both; ``done``: the planned seeds already run) and the claims
(``text``, exactly as the claims table words it, and ``margin`` in AR@1 points for an equivalence claim).
An optional ``plateau: {points, step, max_epochs}`` is the plan's stopping rule for "train longer": a done run
whose validation AR@1 gained more than ``points`` over the last 20 % of its epochs (:func:`plateau_gain`) is
continued from its last checkpoint by ``step`` epochs at a time (the schedule's last learning rate), until it
meets the criterion or has trained ``max_epochs``; until then it counts as *to train longer* and the plan is not
complete. The rule is the same for every arm and seed, so the budget a seed gets never depends on its arm.

The verdict of a planned table is computed over exactly the planned runs: the runs of the table whose row is
an arm and whose seed is one of the arm's planned seeds. Every other run of the table is *exploratory*: shown,
never in a verdict. A plan whose arms are not all done gives *pending* verdicts (an interim look would spend
alpha that no rule here accounts for). ``done`` must list exactly the planned seeds the committed runs hold,
so a plan file says which runs a later session still has to train.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import yaml

from minklocpp.io import atomic_write_text
from minklocpp.reporting.rows import row_of
from minklocpp.reporting.runs import Run, find_runs

PLAN_FILE = "plan.yaml"
PLATEAU_POINTS = 1.0  # preset=converged's criterion (docs/learning.md): the last 20 % of epochs gain <= 1 point


def plateau_gain(history: list[dict], key: str = "ar1") -> float | None:
    """Gain of validation ``key`` (primary) over the last 20 % of the epochs: best of the whole run minus
    best before that stretch (points); None with fewer than 5 epochs."""
    vals = [h["val"].get(key) for h in history if h.get("val", {}).get(key) is not None]
    if len(vals) < 5:
        return None
    cut = len(vals) - max(1, round(0.2 * len(vals)))
    return float(max(vals) - max(vals[:cut]))


@dataclass(frozen=True)
class Plateau:
    """A plan's "train longer" rule (module docstring)."""

    points: float
    step: int
    max_epochs: int

    def next_budget(self, run: Run) -> int | None:
        """The ``trainer.max_epochs`` the finished ``run`` must be continued to, or None when it meets the
        criterion, has no history to judge, or has trained ``max_epochs`` already."""
        gain = plateau_gain(run.history)
        epochs = int((run.config.get("trainer") or {}).get("max_epochs") or 0)
        if gain is None or gain <= self.points or epochs >= self.max_epochs:
            return None
        return min(epochs + self.step, self.max_epochs)


@dataclass(frozen=True)
class Arm:
    """One planned row: its label in the table, how it is trained, its planned and done seeds."""

    row: str
    overrides: str
    seeds: tuple[int, ...]
    done: tuple[int, ...]
    descriptive: bool = False
    source: tuple[str, str] | None = None  # (table, row) of the arm that trains this row's runs


@dataclass(frozen=True)
class PlannedRun:
    """One run a plan still needs: its arm and seed."""

    arm: Arm
    seed: int


@dataclass(frozen=True)
class Plan:
    """A table's plan (module docstring); ``path`` is the file it was read from."""

    path: Path
    table: str
    dataset: str
    budget: str
    preset: str
    epochs: int | None
    seeds: tuple[int, ...]
    arms: tuple[Arm, ...]
    margins: dict[str, float | None] = field(default_factory=dict)
    note: str = ""
    plateau: Plateau | None = None

    @property
    def complete(self) -> bool:
        """Every arm has run every planned seed, and no done run is still to train longer (``plateau``)."""
        return all(set(a.seeds) <= set(a.done) for a in self.arms) and not self.to_extend

    @property
    def progress(self) -> str:
        """'12 of 15 planned runs done' (', 2 to train longer (plateau missed)' under a ``plateau`` rule)."""
        text = f"{sum(len(a.done) for a in self.arms)} of {sum(len(a.seeds) for a in self.arms)} planned runs done"
        return text + (f", {len(self.to_extend)} to train longer (plateau missed)" if self.to_extend else "")

    @cached_property
    def to_extend(self) -> tuple[tuple[str, int, int], ...]:
        """(row, seed, epochs to continue to) of each done run the ``plateau`` rule continues, read from the
        runs archived beside the plan file (for a ``from`` arm: beside its source table's plan)."""
        if self.plateau is None:
            return ()
        out = []
        for arm in self.arms:
            table = arm.source[0] if arm.source else self.table
            row = arm.source[1] if arm.source else arm.row
            folder = self.path.parent.parent / table if arm.source else self.path.parent
            for r in find_runs([folder]) if folder.is_dir() else []:
                seed = int(r.seed) if r.seed is not None else 0
                if row_of(table, r) == row and seed in arm.done and (budget := self.plateau.next_budget(r)):
                    out.append((arm.row, seed, budget))
        return tuple(sorted(out, key=lambda t: (t[1], t[0])))

    def pending(self) -> list[PlannedRun]:
        """The planned runs not done yet that this plan trains itself (not ``from`` another table), seed-major
        (every arm's seed 1, then every arm's seed 2, ..., so a plan cut short stays balanced across its arms),
        the descriptive arms after the arms of its claims."""
        todo = [PlannedRun(a, s) for a in self.arms if a.source is None for s in a.seeds if s not in a.done]
        return sorted(todo, key=lambda t: (t.arm.descriptive, t.arm.seeds.index(t.seed), self.arms.index(t.arm)))

    def arm(self, row: str) -> Arm | None:
        return next((a for a in self.arms if a.row == row), None)

    def margin(self, text: str) -> float | None:
        """The equivalence margin the plan states for the claim ``text`` (None: not an equivalence claim)."""
        return self.margins.get(text)

    def split(self, runs: Iterable[Run]) -> tuple[list[Run], list[Run]]:
        """(planned runs, exploratory runs) of this plan's table.

        Raises:
            ValueError naming the plan file: a planned run of another budget (``epochs``), two runs of one arm
                and seed, or ``done`` lists that differ from the planned seeds the runs hold.
        """
        planned, exploratory = [], []
        held: dict[str, set[int]] = {a.row: set() for a in self.arms}
        for r in runs:
            arm = self.arm(row_of(self.table, r))
            seed = int(r.seed) if r.seed is not None else 0
            if arm is None or seed not in arm.seeds:
                exploratory.append(r)
                continue
            epochs = (r.config.get("trainer") or {}).get("max_epochs")
            if self.epochs is not None and epochs is not None and int(epochs) != self.epochs:
                raise ValueError(
                    f"{self.path}: arm '{arm.row}' seed {seed} ({r.path}) trained {epochs} epochs, "
                    f"the plan's budget is {self.epochs}"
                )
            if seed in held[arm.row]:
                raise ValueError(f"{self.path}: arm '{arm.row}' has two runs with seed {seed} (one is {r.path})")
            held[arm.row].add(seed)
            planned.append(r)
        for a in self.arms:
            if held[a.row] != set(a.done):
                raise ValueError(
                    f"{self.path}: arm '{a.row}' lists done seeds {sorted(a.done)}, but the runs hold planned "
                    f"seeds {sorted(held[a.row])}; update its 'done' list"
                )
        return planned, exploratory


def _ints(value: object, where: str) -> tuple[int, ...]:
    if not isinstance(value, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in value):
        raise ValueError(f"{where} must be a list of integer seeds, got {value!r}")
    if len(set(value)) != len(value):
        raise ValueError(f"{where} lists a seed twice: {value}")
    return tuple(value)


def load_plan(path: str | Path) -> Plan:
    """Read and check one plan file (the module docstring's keys); ValueError naming the file and key."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping with keys table, dataset, budget, seeds, arms, claims")
    for key in ("table", "dataset", "budget", "preset", "seeds", "arms", "claims"):
        if key not in data:
            raise ValueError(f"{path}: no '{key}'")
    for key in ("table", "dataset", "budget", "preset"):
        if not isinstance(data[key], str) or not data[key]:
            raise ValueError(f"{path}: '{key}' must be a non-empty string")
    epochs = data.get("epochs")
    if epochs is not None and (not isinstance(epochs, int) or isinstance(epochs, bool) or epochs < 1):
        raise ValueError(f"{path}: 'epochs' must be a positive integer or null, got {epochs!r}")
    seeds = _ints(data["seeds"], f"{path}: 'seeds'")
    if not isinstance(data["arms"], list) or not data["arms"]:
        raise ValueError(f"{path}: 'arms' must be a non-empty list")
    arms = []
    for i, a in enumerate(data["arms"]):
        where = f"{path}: arms[{i}]"
        if not isinstance(a, dict) or not isinstance(a.get("row"), str) or not isinstance(a.get("overrides"), str):
            raise ValueError(f"{where} needs 'row' (the table's row label) and 'overrides' (strings)")
        arm_seeds = _ints(a["seeds"], f"{where}.seeds") if "seeds" in a else seeds
        done = _ints(a.get("done", []), f"{where}.done")
        if set(done) - set(arm_seeds):
            raise ValueError(f"{where}.done lists seeds {sorted(set(done) - set(arm_seeds))} that are not planned")
        source = a.get("from")
        if source is not None:
            if not (
                isinstance(source, dict) and isinstance(source.get("table"), str) and isinstance(source.get("row"), str)
            ):
                raise ValueError(
                    f"{where}.from must be a mapping with 'table' and 'row' (the arm that trains these runs)"
                )
            source = (source["table"], source["row"])
        arms.append(Arm(a["row"], a["overrides"], arm_seeds, done, bool(a.get("descriptive", False)), source))
    rows = [a.row for a in arms]
    if len(set(rows)) != len(rows):
        raise ValueError(f"{path}: an arm's row is listed twice")
    plateau = data.get("plateau")
    if plateau is not None:
        keys = ("points", "step", "max_epochs")
        ok = (
            isinstance(plateau, dict)
            and set(plateau) == set(keys)
            and all(
                isinstance(plateau[k], (int, float)) and not isinstance(plateau[k], bool) and plateau[k] > 0
                for k in keys
            )
        )
        if not ok or not all(isinstance(plateau[k], int) for k in keys[1:]):
            raise ValueError(
                f"{path}: 'plateau' must be a mapping of points (AR@1 points > 0), step and max_epochs "
                f"(positive integers), got {plateau!r}"
            )
        plateau = Plateau(float(plateau["points"]), plateau["step"], plateau["max_epochs"])
        if epochs is not None:
            raise ValueError(
                f"{path}: 'plateau' continues runs past their first budget, so 'epochs' must be null (got {epochs})"
            )
    margins: dict[str, float | None] = {}
    if not isinstance(data["claims"], list):
        raise ValueError(f"{path}: 'claims' must be a list")
    for i, c in enumerate(data["claims"]):
        if not isinstance(c, dict) or not isinstance(c.get("text"), str):
            raise ValueError(f"{path}: claims[{i}] needs 'text' (the claim as the claims table words it)")
        m = c.get("margin")
        if m is not None and (isinstance(m, bool) or not isinstance(m, (int, float)) or not m > 0):
            raise ValueError(f"{path}: claims[{i}].margin must be a positive number of AR@1 points, got {m!r}")
        margins[c["text"]] = None if m is None else float(m)
    return Plan(
        path,
        data["table"],
        data["dataset"],
        data["budget"],
        data["preset"],
        epochs,
        seeds,
        tuple(arms),
        margins,
        str(data.get("note", "")),
        plateau,
    )


def find_plans(runs: Iterable[Run]) -> list[Plan]:
    """The plan files of the runs' tables: ``plan.yaml`` in the folder holding a run (or its multirun folder),
    and in the folders beside it (``docs/results/*/plan.yaml``: a planned table none of whose runs is done yet)."""
    folders: set[Path] = set()
    for r in runs:
        for parent in list(r.path.resolve().parents)[:2]:
            if (parent / PLAN_FILE).is_file():
                folders.add(parent.parent)
    files = sorted({p.resolve() for f in folders for p in f.glob(f"*/{PLAN_FILE}")})
    plans = [load_plan(p) for p in files]
    seen: dict[tuple[str, str], Path] = {}
    for p in plans:
        key = (p.dataset, p.table)
        if key in seen:
            raise ValueError(f"{p.path}: a second plan for table '{p.table}' of {p.dataset} (the first: {seen[key]})")
        seen[key] = p.path
    return plans


def record_done(path: str | Path, row: str, seed: int) -> bool:
    """Add ``seed`` to the ``done`` list of the arm ``row`` in the plan file ``path``, editing only that line
    (the file's comments and layout stay); False when it was listed already.

    Raises:
        ValueError naming the file: no such arm, the seed is not planned for it, or the arm is not written in
            block style with its own ``done: [...]`` line.
    """
    path = Path(path)
    plan = load_plan(path)
    arm = plan.arm(row)
    if arm is None:
        raise ValueError(f"{path}: no arm with row '{row}'")
    if seed not in arm.seeds:
        raise ValueError(f"{path}: seed {seed} is not planned for arm '{row}' (planned: {list(arm.seeds)})")
    if seed in arm.done:
        return False
    lines = path.read_text().splitlines(keepends=True)
    index = plan.arms.index(arm)
    starts = [i for i, line in enumerate(lines) if line.lstrip().startswith("- row:")]
    if len(starts) != len(plan.arms):
        raise ValueError(f"{path}: every arm must start with its own '- row:' line to be updated")
    end = starts[index + 1] if index + 1 < len(starts) else len(lines)
    hits = [i for i in range(starts[index], end) if lines[i].lstrip().startswith("done:")]
    if len(hits) != 1:
        raise ValueError(f"{path}: arm '{row}' needs exactly one 'done: [...]' line to be updated")
    line = lines[hits[0]]
    indent = line[: len(line) - len(line.lstrip())]
    done = sorted(set(arm.done) | {seed}, key=arm.seeds.index)
    lines[hits[0]] = f"{indent}done: [{', '.join(map(str, done))}]\n"
    text = "".join(lines)
    atomic_write_text(path, text)
    if load_plan(path).arm(row).done != tuple(done):  # the edit must mean what it says
        raise ValueError(f"{path}: updating arm '{row}' did not give done = {done}")
    return True
