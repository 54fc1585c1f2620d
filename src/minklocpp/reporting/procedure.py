"""The paper's procedure for the loss weights (Sec. III-B), as the suite carries it out: three steps, each
decided by runs named in a plan before they were trained and by a rule fixed with them (docs/statistics.md,
"The paper's procedure").

1. **Diagnose** on the planned α = β = 0 runs of ``loss_weights_converged`` (`DIAGNOSE`: seeds 1–5,
   ``preset=converged``): per seed, RGB's overfitting gap minus 3D's, in points (val − train active-triplet
   fraction at the last epoch, ``diagnostics.json``). The dominating modality is RGB when their mean over the
   planned seeds is > 0, else 3D (the paper reads its table without a test; the claims table tests the gap).
2. **Tune** the weight of the other modality's loss term with the dominating one's at 0 (Sec. III-B: "it's
   sufficient to tune only one parameter ... the weight for the non-dominating modality"): α (the cloud term)
   when RGB dominates, β (the image term) when 3D does, over `GRID` on the planned runs of ``procedure_sweep``
   (``preset=sweep``, ``data=synthetic_val3``, seeds 1–3; both grids are planned, so the plan does not depend on
   step 1). The choice is the weight with the highest mean best validation AR@1 of the fused descriptor
   (``results.json`` ``val_ar1_best``; the test set is never read), a tie going to the smaller weight.
3. **Train** the chosen weights at ``preset=converged`` with seeds 1–5 (``procedure_converged``), beside the
   fused loss alone (α = β = 0) and the paper's weights (α = 0.5, β = 0), both the other converged tables' runs.
   The arm is added to that plan once step 2 has chosen; `check_procedure_plan` refuses any other arm.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from minklocpp.reporting.plans import Plan
from minklocpp.reporting.rows import loss_weights, loss_weights_label
from minklocpp.reporting.runs import Run

DIAGNOSE_TABLE, DIAGNOSE_WEIGHTS = "loss_weights_converged", (0.0, 0.0)
TUNE_TABLE = "procedure_sweep"
TRAIN_TABLE = "procedure_converged"
GRID = (0.0, 0.2, 0.5, 0.8)
PAPER_WEIGHTS = (0.5, 0.0)
# the modality that dominates -> the loss weight that is tuned (the other modality's term)
TUNED = {"image": "α", "cloud": "β"}
MODALITY = {"image": "RGB", "cloud": "3D"}


def grid(dominating: str) -> list[tuple[float, float]]:
    """The (α, β) of step 2 when ``dominating`` ("image" / "cloud") dominates: the other modality's weight on
    `GRID`, the dominating one's 0."""
    return [(w, 0.0) if dominating == "image" else (0.0, w) for w in GRID]


def overfitting_gap(run: Run) -> float | None:
    """RGB's overfitting gap minus 3D's (val − train active-triplet fraction at the last epoch), points."""
    final = (run.diagnostics or {}).get("final") or {}
    train, val = final.get("train") or {}, final.get("val") or {}
    if any(s.get(h) is None for s in (train, val) for h in ("image", "cloud")):
        return None
    return 100.0 * ((val["image"] - train["image"]) - (val["cloud"] - train["cloud"]))


@dataclass
class TuningRow:
    """One weight of step 2's grid: its (α, β), the best validation AR@1 of each planned seed, and the mean."""

    weights: tuple[float, float]
    values: dict[int, float]

    @property
    def mean(self) -> float:
        return float(np.mean(list(self.values.values()))) if self.values else math.nan


@dataclass
class Choice:
    """What the procedure has decided so far: ``dominating`` after step 1, ``weights`` after step 2; each step's
    sentence says what decided it (or what it waits for)."""

    diagnosis: str
    tuning: str
    dominating: str | None = None
    weights: tuple[float, float] | None = None
    gaps: dict[int, float] = field(default_factory=dict)
    rows: list[TuningRow] = field(default_factory=list)

    @property
    def training(self) -> str:
        """Step 3's sentence."""
        if self.weights is None:
            return "step 3 waits for step 2"
        if self.weights in (DIAGNOSE_WEIGHTS, PAPER_WEIGHTS):
            return (
                f"step 3: the chosen weights {loss_weights_label(self.weights)} are a comparison arm already "
                f"(trained by another converged table): nothing more to train"
            )
        weights = loss_weights_label(self.weights)
        return f"step 3: train {weights} at preset=converged_round2, seeds 1–5 ({TRAIN_TABLE})"

    def text(self) -> str:
        return "; ".join((self.diagnosis, self.tuning, self.training))


def _planned(plans: Mapping[str, Plan], table: str, runs: Mapping[str, list[Run]]) -> tuple[Plan | None, list[Run]]:
    plan = plans.get(table)
    if plan is None:
        return None, []
    planned, _ = plan.split(runs.get(table, []))
    return plan, planned


def procedure_choice(runs: Mapping[str, list[Run]], plans: Mapping[str, Plan]) -> Choice:
    """Steps 1 and 2 from the planned runs: ``runs`` maps a table name to its runs (``loss_weights_converged``'s
    α = β = 0 arm and ``procedure_sweep``), ``plans`` a table name to its plan."""
    plan, planned = _planned(plans, DIAGNOSE_TABLE, runs)
    arm = plan.arm(loss_weights_label(DIAGNOSE_WEIGHTS)) if plan else None
    if arm is None:
        return Choice(
            f"step 1 has no plan: no '{loss_weights_label(DIAGNOSE_WEIGHTS)}' arm in a {DIAGNOSE_TABLE} plan",
            "step 2 waits for step 1",
        )
    zero = {int(r.seed): r for r in planned if loss_weights(r) == DIAGNOSE_WEIGHTS}
    if set(zero) != set(arm.seeds):
        return Choice(
            f"step 1 (diagnose, {DIAGNOSE_TABLE}): {len(zero)} of {len(arm.seeds)} planned {arm.row} runs done",
            "step 2 waits for step 1",
        )
    gaps = {s: overfitting_gap(r) for s, r in sorted(zero.items())}
    missing = [s for s, g in gaps.items() if g is None]
    if missing:
        raise ValueError(
            f"{zero[missing[0]].path}: no active-triplet fractions in diagnostics.json, which step 1 "
            "of the procedure reads"
        )
    mean = float(np.mean(list(gaps.values())))
    dominating = "image" if mean > 0 else "cloud"
    diagnosis = (
        f"step 1 (diagnose, {DIAGNOSE_TABLE} {arm.row}, seeds {', '.join(map(str, gaps))}): RGB gap − 3D gap "
        f"{', '.join(f'{g:+.1f}' for g in gaps.values())}, mean {mean:+.1f} points: {MODALITY[dominating]} "
        f"dominates, so {TUNED[dominating]} is tuned"
    )
    choice = Choice(diagnosis, "", dominating, gaps=gaps)
    tune_plan, tuned = _planned(plans, TUNE_TABLE, runs)
    if tune_plan is None:
        choice.tuning = f"step 2 has no plan ({TUNE_TABLE})"
        return choice
    wanted = grid(dominating)
    arms = {w: tune_plan.arm(loss_weights_label(w)) for w in wanted}
    absent = [loss_weights_label(w) for w, a in arms.items() if a is None]
    if absent:
        raise ValueError(f"{tune_plan.path}: no arm '{absent[0]}', which step 2 of the procedure needs")
    rows = []
    for w in wanted:
        values = {
            int(r.seed): float(r.results["val_ar1_best"])
            for r in tuned
            if loss_weights(r) == w and r.results.get("val_ar1_best") is not None
        }
        rows.append(TuningRow(w, values))
    choice.rows = rows
    done = sum(len(r.values) for r in rows)
    planned_runs = sum(len(arms[w].seeds) for w in wanted)
    if any(set(r.values) != set(arms[r.weights].seeds) for r in rows):
        choice.tuning = f"step 2 (tune {TUNED[dominating]}, {TUNE_TABLE}): {done} of {planned_runs} planned runs done"
        return choice
    best = max(rows, key=lambda r: (round(r.mean, 9), -max(r.weights)))  # a tie goes to the smaller weight
    choice.weights = best.weights
    choice.tuning = (
        f"step 2 (tune {TUNED[dominating]} on validation, {TUNE_TABLE}): best validation AR@1 "
        + ", ".join(f"{loss_weights_label(r.weights)} {r.mean:.1f}" for r in rows)
        + f": {loss_weights_label(best.weights)} is chosen"
    )
    return choice


def check_procedure_plan(plan: Plan, choice: Choice) -> None:
    """Step 3's plan holds the two comparison arms and, once step 2 has chosen, at most the chosen weights' arm.

    Raises:
        ValueError naming the plan file: an arm of other weights, or one added before step 2 chose.
    """
    fixed = {loss_weights_label(DIAGNOSE_WEIGHTS), loss_weights_label(PAPER_WEIGHTS)}
    extra = [a.row for a in plan.arms if a.row not in fixed]
    if not extra:
        return
    if choice.weights is None:
        raise ValueError(
            f"{plan.path}: arm '{extra[0]}' was added before step 2 of the procedure chose ({choice.tuning})"
        )
    wanted = loss_weights_label(choice.weights)
    if extra != [wanted]:
        raise ValueError(f"{plan.path}: step 3 trains only the weights step 2 chose ({wanted}), not {extra}")
