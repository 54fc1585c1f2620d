"""The paper's claims (Section IV, the ablation study) checked against the suite's runs.

Each claim is one row: *holds*, *does not hold*, *equivalent* (a claim the paper states as a tie) or *not
resolved* (with the minimal detectable effect at the planned seeds), or *pending* (its plan is not done yet),
with the suite's numbers and the run folders they came from. A claim is made of elementary tests:

* "A beats B": the paired t over seeds of `minklocpp.reporting.statistics.paired_t` (seeds x places); holds
  when the difference is resolved positive, does not hold when resolved negative.
* "X is the best of a group": one test per other member; holds when X is resolved better than every one
  (an intersection-union test), does not hold when any one is resolved better than X.
* "A and B are alike (within +-m AR@1 points)": per pair, a TOST with the margin m and the test that the
  difference lies beyond it; *equivalent* when every TOST rejects, does not hold when one difference is
  resolved beyond the margin.
* the dominating-modality claims: one-sample t-tests over seeds of the active-triplet gaps of the diagnostics.

A claim gets one p-value from its tests (`claim_p`: the intersection-union test for "best" and "alike"), and
"resolved" is at alpha = 0.05 after Holm's correction over its *family*: the claims of one table (Tab. III, IV,
V, VI, the recipe table) at one budget, named in the claims table. A table with a plan
(`minklocpp.reporting.plans`) is judged on its planned runs only; its other runs are listed as exploratory; an
unfinished plan gives pending verdicts (with the interim numbers, outside the family). The claims table prints
each claim's verdict at every budget side by side and flags a claim whose verdict depends on the budget.

The runs are those of the ablation sweeps (``ablation.table`` in their config: modality, loss_weights,
pooling, aggregation, recipes, and their ``*_converged`` repeats), of one dataset; training-free baselines
(``src/baseline.py``) of the same test set give the floor rows. The paper's Tab. VII claims (localisation per
condition, `minklocpp.reporting.conditions`) come from the conditions runs of a conditions plan
(`conditions_verdicts`): their family is "Tab. VII", their planned runs the *evaluated* ones.
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from minklocpp.reporting import conditions
from minklocpp.reporting.comparisons import PLACE_BOOTSTRAP, ar1_summary, compare
from minklocpp.reporting.plans import Plan, find_plans
from minklocpp.reporting.procedure import DIAGNOSE_WEIGHTS, PAPER_WEIGHTS, TRAIN_TABLE, Choice
from minklocpp.reporting.report import (
    CONVERGED,
    MODALITY_LABEL,
    _fusion,
    _md,
    _pooling,
    baseline_name,
    baselines_for,
    best_baselines,
    by_loss_weights,
    by_recipe,
    choice_of,
    epochs_label,
    is_baseline,
    latest_per_baseline,
    planned_tables,
    recipe_label,
    row_of,
    shared_rows_by_budget,
    with_sources,
)
from minklocpp.reporting.rows import (
    loss_weights,
    loss_weights_label,
    matches_published_v2,
    modality_dropout,
    uses_v2_backbone,
    uses_v2_recipe,
)
from minklocpp.reporting.runs import Run
from minklocpp.reporting.statistics import ALPHA, Comparison, format_p, holm, one_sample_t, summarize

HOLDS, FAILS, UNRESOLVED, EQUIVALENT, PENDING = "holds", "does not hold", "not resolved", "equivalent", "pending"
PRIMARY_HEAD = {"image": "image", "cloud": "cloud", "multimodal": "fused"}
DEFAULT_MARGIN = 3.0  # AR@1 points: the equivalence margin of a tie claim when no plan states one
# the rules that combine a claim's tests (module docstring)
BEATS, BEST, ALIKE, POSITIVE, OPPOSITE = "beats", "best", "alike", "positive", "opposite"


@dataclass
class Test:
    """One elementary test of a claim: a paired comparison (or a one-sample test over seeds)."""

    label: str
    comparison: Comparison | None
    error: str = ""


@dataclass
class Claim:
    """One claim of the paper and the suite's verdict on it at one budget."""

    text: str
    paper: str
    rule: str
    tests: list[Test]
    runs: tuple[str, ...]
    budget: str = ""
    planned_seeds: int | None = None
    context: str = ""  # what the tests compare (AR@1 of each arm)
    exploratory: str = ""
    pending: str = ""
    verdict: str = ""
    evidence: str = ""
    extra: str = ""  # a sentence the verdict adds (e.g. which modality the diagnostic names)
    family: str = ""
    table: str = ""  # the table the claim is about (its Holm family at its budget)
    p_value: float = math.nan  # the claim's p-value (its tests combined by its rule), before the family's correction
    adjusted: float = math.nan  # after Holm over the family
    direction: str = (
        ""  # what a rejection says: "+" / "-" (a difference), "alike" / "beyond" (a tie), "opposite" / "same"
    )


PAPER = {
    "RGB + 3D beats 3D only": "96.7 vs 94.5 AR@1 (Tab. IV)",
    "RGB + 3D beats RGB only": "96.7 vs 86.8 AR@1 (Tab. IV)",
    "3D only beats RGB only": "94.5 vs 86.8 AR@1 (Tab. IV)",
    "the multi-head loss helps: α = 0.5, β = 0 beats the fused loss alone (α = β = 0)": (
        "96.7 vs 94.4 AR@1 (Tab. III)"
    ),
    "GeM is the best 3D pooling": "GeM 94.5; MAC 91.6, NetVLAD-CG 89.8, NetVLAD 89.2, SPoC 86.7 AR@1 (Tab. V)",
    "GeM beats SPoC for RGB": "86.8 vs 76.9 AR@1 (Tab. V)",
    "an FC layer or an MLP after the concatenation does not help (it lowers AR@1)": (
        "96.7 → 87.8 (FC), 86.6 (MLP) (Tab. VI)"
    ),
    "MinkLoc3Dv2 beats MinkLoc3D": "96.3 vs 93.0 AR@1 on Oxford (the MinkLoc3Dv2 paper)",
    "MinkLoc++, v2 recipe beats MinkLoc3Dv2": "— (not in either paper)",
    "MinkLoc++, v2 recipe beats MinkLoc++": "— (not in either paper)",
}
DOMINATES = (
    "with the fused loss alone (α = β = 0) one modality dominates: fewer active triplets than the other "
    "on training data, more on validation data"
)
OVERFITS = (
    "with the fused loss alone (α = β = 0) the active-triplet gap names RGB as the dominating modality: "
    "its overfitting gap (val − train active triplets) exceeds 3D's"
)
PAPER[DOMINATES] = "RGB dominates: RGB − PC = −52 (train), +24 (val) (Tab. III)"
PAPER[OVERFITS] = "RGB gap − PC gap = +24 − (−52) = +76 points (Tab. III)"
# the MinkLoc3Dv2 paper's numbers are for its published recipe: shown only beside a claim whose arm follows it
# (rows.matches_published_v2); the recipe tables of batches of 32 at LR 3e-3 get this instead
OXFORD_V2 = "96.3 vs 93.0 AR@1 on Oxford (the MinkLoc3Dv2 paper: batch 2048, LR 1e-3, 400 epochs, raw descriptors)"
NOT_PUBLISHED_V2 = "— (the MinkLoc3Dv2 paper's Oxford 96.3 vs 93.0 is for its published recipe; this arm: {recipe})"
# modality dropout against the multi-head loss (issue 26: MinkLoc++v2's remedy, CSIRO's M3GA-Wild recipe)
DROPOUT_HELPS = "modality dropout helps the fused loss alone: with α = β = 0, dropout beats no dropout"
DROPOUT_VS_MULTI_HEAD = (
    "modality dropout with the fused loss alone (α = β = 0) beats the multi-head loss (α = 0.5, β = 0)"
)
BOTH_VS_MULTI_HEAD = "modality dropout on top of the multi-head loss (α = 0.5, β = 0) beats the multi-head loss alone"
DROPOUT_PAPER = "— (not in the paper; MinkLoc++v2 uses dropout at rate 0.667)"
PAPER.update({DROPOUT_HELPS: DROPOUT_PAPER, DROPOUT_VS_MULTI_HEAD: DROPOUT_PAPER, BOTH_VS_MULTI_HEAD: DROPOUT_PAPER})
# the MinkLoc3Dv2 recipe as published, as far as this machine goes (docs/results/recipes_v2_converged)
V2_PUBLISHED = (
    "MinkLoc3Dv2 on its published recipe (batch ≥ 128 through the staged backward, several positives per "
    "anchor, LR 1e-3) beats MinkLoc3D"
)
PP_V2_VS_V2 = "MinkLoc++ on the published v2 recipe beats MinkLoc3Dv2 on it"
PP_V2_VS_PP = "MinkLoc++ on the published v2 recipe beats MinkLoc++"
PAPER.update({V2_PUBLISHED: OXFORD_V2, PP_V2_VS_V2: "— (not in either paper)"})
PAPER.update({PP_V2_VS_PP: "— (not in either paper)"})
# the paper's procedure (Sec. III-B; minklocpp.reporting.procedure)
PROCEDURE_HELPS = (
    "the paper's procedure (Sec. III-B) helps: the weights it chooses beat the fused loss alone (α = β = 0)"
)
PROCEDURE_VS_PAPER = "the weights the procedure chooses beat the paper's (α = 0.5, β = 0)"
PAPER.update(
    {
        PROCEDURE_HELPS: "96.7 vs 94.4 AR@1 (Tab. III: the procedure chose α = 0.5, β = 0)",
        PROCEDURE_VS_PAPER: "— (the paper's weights are its procedure's choice on Oxford)",
    }
)


def rgb_pooling_alike(margin: float) -> str:
    return f"RGB poolings other than SPoC are alike: GeM within ±{margin:g} AR@1 of MAC, NetVLAD and NetVLAD-CG"


def concat_addition_alike(margin: float) -> str:
    return f"concatenation and addition are alike: within ±{margin:g} AR@1"


def _where(runs: Iterable[Run]) -> tuple[str, ...]:
    """The folders holding the runs (a multirun folder rather than each of its jobs)."""
    out = set()
    for r in runs:
        parent = r.path.parent if (r.path.parent / "multirun.yaml").is_file() else r.path
        out.add(os.path.relpath(parent))
    return tuple(sorted(out))


def _test(
    a_label: str, a: list[Run], a_head: str, b_label: str, b: list[Run] | Run, b_head: str, margin: float | None = None
) -> tuple[Test, str]:
    """(the test of A against B, 'A 61.1 ± 4.2 [..] vs B ...': the arms' AR@1)."""
    b_sum = ar1_summary([b] if isinstance(b, Run) else b, b_head)
    context = f"{a_label} {ar1_summary(a, a_head)} vs {b_label} {b_sum}"
    label = f"{a_label} − {b_label}"
    try:
        return Test(label, compare(a, a_head, b, b_head, margin=margin, n_boot=PLACE_BOOTSTRAP)), context
    except ValueError as e:
        return Test(label, None, str(e)), context


def _beats(
    text: str,
    a_label: str,
    a: list[Run],
    a_head: str,
    b_label: str,
    b: list[Run] | Run,
    b_head: str,
    paper: str | None = None,
) -> Claim:
    t, context = _test(a_label, a, a_head, b_label, b, b_head)
    runs = a + ([b] if isinstance(b, Run) else b)
    return Claim(text, paper or PAPER[text], BEATS, [t], _where(runs), context=context)


def _group(
    text: str, rule: str, label: str, group: Mapping[str, list[Run]], head: str, margin: float | None = None
) -> Claim:
    """``label`` against every other member of ``group`` (rule BEST or ALIKE)."""
    ref = group[label]
    tests, lines = [], [f"{label} {ar1_summary(ref, head)}"]
    for other, runs in group.items():
        if other == label:
            continue
        t, _ = _test(label, ref, head, other, runs, head, margin)
        tests.append(t)
        lines.append(f"{other} {ar1_summary(runs, head)}")
    return Claim(text, PAPER.get(text, ""), rule, tests, _where(sum(group.values(), [])), context="; ".join(lines))


def _modality_claims(
    runs: list[Run], baselines: list[Run], margin: Callable[[Callable[[float], str], float], float]
) -> list[Claim]:
    groups: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        groups[r.config.modality.name].append(r)
    out = []
    for a, b, text in (
        ("multimodal", "cloud", "RGB + 3D beats 3D only"),
        ("multimodal", "image", "RGB + 3D beats RGB only"),
        ("cloud", "image", "3D only beats RGB only"),
    ):
        if a in groups and b in groups:
            out.append(
                _beats(
                    text, MODALITY_LABEL[a], groups[a], PRIMARY_HEAD[a], MODALITY_LABEL[b], groups[b], PRIMARY_HEAD[b]
                )
            )
    best = best_baselines(baselines)
    for modality, head in PRIMARY_HEAD.items():
        if modality in groups and head in best:
            b = best[head]
            out.append(
                _beats(
                    f"the learned {head} descriptor beats the best training-free one ({baseline_name(b)})",
                    MODALITY_LABEL[modality],
                    groups[modality],
                    head,
                    baseline_name(b),
                    b,
                    head,
                    "— (the suite's floor)",
                )
            )
    return out


def _loss_weight_claims(runs: list[Run], margin: Callable[[Callable[[float], str], float], float]) -> list[Claim]:
    groups = by_loss_weights(runs)
    out = []
    if (0.5, 0.0) in groups and (0.0, 0.0) in groups:
        out.append(
            _beats(
                "the multi-head loss helps: α = 0.5, β = 0 beats the fused loss alone (α = β = 0)",
                "α = 0.5, β = 0",
                groups[(0.5, 0.0)],
                "fused",
                "α = β = 0",
                groups[(0.0, 0.0)],
                "fused",
            )
        )
    if (0.0, 0.0) in groups:
        out += [_dominating_claim(groups[(0.0, 0.0)]), _overfitting_gap_claim(groups[(0.0, 0.0)])]
    return out


def _gap(run: Run, split: str) -> float | None:
    """Active triplets (% of mined) image minus cloud at the end of training, from the diagnostics."""
    final = ((run.diagnostics or {}).get("final") or {}).get(split) or {}
    if final.get("image") is None or final.get("cloud") is None:
        return None
    return 100.0 * (float(final["image"]) - float(final["cloud"]))


def _dominating_claim(runs: list[Run]) -> Claim:
    tests = [
        Test(f"RGB − PC active triplets, {split}", one_sample_t(_gap(r, split) for r in runs))
        for split in ("train", "val")
    ]
    return Claim(
        DOMINATES, PAPER[DOMINATES], OPPOSITE, tests, _where(runs), context="points, mean [95 % CI] over seeds"
    )


def _overfitting_gap(run: Run) -> float | None:
    """RGB's overfitting gap (val minus train active triplets) minus 3D's, points; the suite's diagnostic
    names the modality with the larger gap as the dominating one."""
    train, val = _gap(run, "train"), _gap(run, "val")
    return None if train is None or val is None else val - train


def _overfitting_gap_claim(runs: list[Run]) -> Claim:
    test = Test("RGB gap − PC gap", one_sample_t(_overfitting_gap(r) for r in runs))
    return Claim(OVERFITS, PAPER[OVERFITS], POSITIVE, [test], _where(runs), context="points, mean [95 % CI] over seeds")


def _pooling_claims(runs: list[Run], margin: Callable[[Callable[[float], str], float], float]) -> list[Claim]:
    out = []
    groups: dict[str, dict[str, list[Run]]] = {m: defaultdict(list) for m in ("cloud", "image")}
    for r in runs:
        if r.config.modality.name in groups:
            groups[r.config.modality.name][_pooling(r)].append(r)
    cloud, image = groups["cloud"], groups["image"]
    if "GeM" in cloud and len(cloud) > 1:
        out.append(_group("GeM is the best 3D pooling", BEST, "GeM", cloud, "cloud"))
    if "GeM" in image:
        if "SPoC" in image:
            out.append(_beats("GeM beats SPoC for RGB", "GeM", image["GeM"], "image", "SPoC", image["SPoC"], "image"))
        alike = {k: v for k, v in image.items() if k in ("GeM", "MAC", "NetVLAD", "NetVLAD-CG")}
        if len(alike) > 1:
            m = margin(rgb_pooling_alike, DEFAULT_MARGIN)
            claim = _group(rgb_pooling_alike(m), ALIKE, "GeM", alike, "image", margin=m)
            claim.paper = "GeM 86.8; MAC, NetVLAD 86.9, NetVLAD-CG 86.1 AR@1 (Tab. V): all but SPoC (76.9) alike"
            out.append(claim)
    return out


def _aggregation_claims(runs: list[Run], margin: Callable[[Callable[[float], str], float], float]) -> list[Claim]:
    group: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        kind, head = _fusion(r)
        group[kind if head == "-" else f"{kind} + {head}"].append(r)
    out = []
    if "Concatenation" in group and "Addition" in group:
        m = margin(concat_addition_alike, DEFAULT_MARGIN)
        claim = _group(
            concat_addition_alike(m),
            ALIKE,
            "Concatenation",
            {k: group[k] for k in ("Concatenation", "Addition")},
            "fused",
            margin=m,
        )
        claim.paper = "96.7 vs 96.7 AR@1 (Tab. VI)"
        out.append(claim)
    heads = {k: v for k, v in group.items() if k in ("Concatenation", "Concatenation + FC", "Concatenation + MLP")}
    if "Concatenation" in heads and len(heads) > 1:
        out.append(
            _group(
                "an FC layer or an MLP after the concatenation does not help (it lowers AR@1)",
                BEST,
                "Concatenation",
                heads,
                "fused",
            )
        )
    return out


def _recipe_claims(runs: list[Run], margin: Callable[[Callable[[float], str], float], float]) -> list[Claim]:
    """The follow-up's claims (MinkLoc3Dv2, ICPR 2022) and the question it raises for MinkLoc++: does the fusion
    still help on top of the v2 recipe?"""
    groups = by_recipe(runs)
    out = []
    for a, b, a_label, b_label, a_head, b_head in (
        (("cloud", True, True), ("cloud", False, False), "MinkLoc3Dv2", "MinkLoc3D", "cloud", "cloud"),
        (("multimodal", True, True), ("cloud", True, True), "MinkLoc++, v2 recipe", "MinkLoc3Dv2", "fused", "cloud"),
        (
            ("multimodal", True, True),
            ("multimodal", False, False),
            "MinkLoc++, v2 recipe",
            "MinkLoc++",
            "fused",
            "fused",
        ),
    ):
        if groups.get(a) and groups.get(b):
            claim = _beats(f"{a_label} beats {b_label}", a_label, groups[a], a_head, b_label, groups[b], b_head)
            if claim.text == "MinkLoc3Dv2 beats MinkLoc3D":
                v2 = groups[a]
                claim.paper = (
                    OXFORD_V2
                    if all(matches_published_v2(r) for r in v2)
                    else NOT_PUBLISHED_V2.format(recipe="; ".join(sorted({recipe_label(r) for r in v2})))
                )
            out.append(claim)
    return out


def _recipe_v2_claims(runs: list[Run], margin: Callable[[Callable[[float], str], float], float]) -> list[Claim]:
    """The MinkLoc3Dv2 paper's claim on its published recipe (as far as this machine goes: `rows.matches_published_v2`)
    and the fusion's question on top of it; the MinkLoc3D / MinkLoc++ arms are those models on their own recipe."""
    groups: dict[tuple[str, bool], list[Run]] = defaultdict(list)
    for r in runs:
        published = matches_published_v2(r)
        if published or (not uses_v2_recipe(r) and not uses_v2_backbone(r)):
            groups[(r.config.modality.name, published)].append(r)
    out = []
    for a, b, text, a_label, b_label, a_head, b_head in (
        (("cloud", True), ("cloud", False), V2_PUBLISHED, "MinkLoc3Dv2", "MinkLoc3D", "cloud", "cloud"),
        (("multimodal", True), ("cloud", True), PP_V2_VS_V2, "MinkLoc++, v2", "MinkLoc3Dv2", "fused", "cloud"),
        (("multimodal", True), ("multimodal", False), PP_V2_VS_PP, "MinkLoc++, v2", "MinkLoc++", "fused", "fused"),
    ):
        if groups.get(a) and groups.get(b):
            out.append(_beats(text, a_label, groups[a], a_head, b_label, groups[b], b_head))
    return out


def _dropout_claims(runs: list[Run], margin: Callable[[Callable[[float], str], float], float]) -> list[Claim]:
    """Modality dropout against no dropout (both with the fused loss alone), against the multi-head loss, and on top
    of it; rows told by `rows.modality_dropout` and the loss weights."""
    groups: dict[tuple[bool, tuple[float, float]], list[Run]] = defaultdict(list)
    for r in runs:
        groups[(modality_dropout(r) is not None, loss_weights(r))].append(r)
    zero, paper = DIAGNOSE_WEIGHTS, PAPER_WEIGHTS
    out = []
    for a, b, text, a_label, b_label in (
        ((True, zero), (False, zero), DROPOUT_HELPS, "dropout, α = β = 0", "α = β = 0"),
        ((True, zero), (False, paper), DROPOUT_VS_MULTI_HEAD, "dropout, α = β = 0", "α = 0.5, β = 0"),
        ((True, paper), (False, paper), BOTH_VS_MULTI_HEAD, "dropout, α = 0.5, β = 0", "α = 0.5, β = 0"),
    ):
        if groups.get(a) and groups.get(b):
            out.append(_beats(text, a_label, groups[a], "fused", b_label, groups[b], "fused"))
    return out


def _procedure_claims(
    runs: list[Run], margin: Callable[[Callable[[float], str], float], float], choice: Choice | None = None
) -> list[Claim]:
    """The weights the paper's procedure chooses (`procedure.procedure_choice`) against the fused loss alone and
    against the paper's weights; pending until the procedure has chosen and its arm is in the plan and trained."""
    groups = by_loss_weights(runs)
    out = []
    for text, other, other_label in (
        (PROCEDURE_HELPS, DIAGNOSE_WEIGHTS, "α = β = 0"),
        (PROCEDURE_VS_PAPER, PAPER_WEIGHTS, "α = 0.5, β = 0"),
    ):
        if choice is None or choice.weights is None:
            why = choice.text() if choice is not None else "the procedure's steps 1 and 2 have no plans"
            out.append(Claim(text, PAPER[text], BEATS, [], _where(runs), pending=f"pending: {why}"))
            continue
        label = loss_weights_label(choice.weights)
        if choice.weights == other:
            same = f"the procedure chose {label}: the same runs, nothing to compare"
            t = Test(f"{label} − {other_label}", None, same)
            out.append(Claim(text, PAPER[text], BEATS, [t], _where(runs), context=choice.text()))
        elif not groups.get(choice.weights) or not groups.get(other):
            out.append(
                Claim(
                    text,
                    PAPER[text],
                    BEATS,
                    [],
                    _where(runs),
                    pending=f"pending: step 3's arm {label} has no runs yet ({choice.text()})",
                )
            )
        else:
            claim = _beats(
                text, label, groups[choice.weights], "fused", other_label, groups[other], "fused", PAPER[text]
            )
            claim.extra = f"the procedure: {choice.diagnosis}; {choice.tuning}"
            out.append(claim)
    return out


# the Holm families: the claims of one table at one budget
FAMILY = {
    "modality": "Tab. IV",
    "loss_weights": "Tab. III",
    "pooling": "Tab. V",
    "aggregation": "Tab. VI",
    "recipes": "MinkLoc3Dv2 recipe",
    "recipes_v2": "MinkLoc3Dv2 recipe as published",
    "dropout": "modality dropout",
    "procedure": "Sec. III-B procedure",
}
CLAIMS: dict[str, Callable[..., list[Claim]]] = {
    "modality": _modality_claims,
    "loss_weights": _loss_weight_claims,
    "pooling": _pooling_claims,
    "aggregation": _aggregation_claims,
    "recipes": _recipe_claims,
    "recipes_v2": _recipe_v2_claims,
    "dropout": _dropout_claims,
    "procedure": _procedure_claims,
}


def _builder(table: str) -> Callable[..., list[Claim]] | None:
    return CLAIMS.get(table.removesuffix(CONVERGED))


TAB_VII = "Tab. VII"  # the family of the conditions claims (the paper's RobotCar Seasons table)
TAB_VII_NOTE = (
    f"{TAB_VII} (docs/results/conditions/plan.yaml): the differences are in localised % (the top-1 within 5 m and "
    "10°), the mean over the claim's conditions of each condition's share, per seed and paired per query (the same "
    "queries for every row); the rain claim compares conditions of the 3D row, different visits, so it pairs them "
    "by place: at each place rain and another day condition visit, the mean of the other day conditions' shares "
    "minus rain's, averaged over those places. The seeds x places rule of docs/statistics.md decides each test (the "
    "place-bootstrap SE is shown for the per-query tests only). A planned run counts once evaluated on the plan's "
    "dataset and archived in docs/results/conditions; the plan's done lists count trained runs."
)


def _localised(runs: Iterable[Run], conds: tuple[str, ...]) -> str:
    """'61.0 ± 4.0 [..]': the mean localised % over ``conds`` of each run's own descriptor, over the runs (seeds)."""

    def rate(r: Run) -> float:
        res = r.results["conditions"]["heads"][conditions.head_of(r)]
        return float(sum(float(res[c]["success"]) for c in conds) / len(conds))

    return str(summarize(rate(r) for r in runs))


def _conditions_context(claim: conditions.ConditionClaim, rows: Mapping[str, list[Run]]) -> str:
    """What the claim's tests compare: each row's mean localised % over the tests' conditions, over seeds."""
    parts, seen = [], set()
    for t in claim.tests:
        if t.b is None:
            row = t.label.split(":")[0]
            rain = tuple(c for c in t.conditions if c == "rain")
            others = tuple(c for c in t.conditions if c != "rain")
            parts.append(
                f"{row}: {', '.join(others)} {_localised(rows[row], others)} vs rain "
                f"{_localised(rows[row], rain)}; matched on the {t.table.shape[1]} places both visit"
            )
        else:
            for row in t.label.split(" − "):
                if row not in seen:
                    seen.add(row)
                    parts.append(f"{row} {_localised(rows[row], t.conditions)}")
    conds = next((t.conditions for t in claim.tests if t.b is not None), ())
    where = f"localised % (5 m, 10°) over {', '.join(conds)}, mean ± std [95 % CI] over seeds: " if conds else ""
    return where + "; ".join(parts)


def conditions_verdicts(runs: list[Run], plans: Iterable[Plan]) -> dict[str, list[Claim]]:
    """dataset -> the Tab. VII claims of each conditions plan (``table: conditions``), judged over the plan's planned
    runs as `conditions.plan_state` counts them (evaluated and archived, not merely trained): the paired tests of
    `conditions.conditions_claims` under the round's rule (`conditions.comparison_of`; an evaluation of an older
    checkpoint than its source run in ``runs`` reports does not count), Holm over the three
    (family "Tab. VII, <budget>"), pending with the plan's progress until every planned run is evaluated; the other
    conditions runs of the dataset are exploratory.

    Raises:
        ValueError naming the plan file: a claim the plan lists that the suite does not make, or a complete plan
            whose runs cannot form a claim.
    """
    out: dict[str, list[Claim]] = {}
    for plan in plans:
        if plan.table != conditions.PLAN_TABLE:
            continue
        state = conditions.plan_state(plan, runs, [r for r in runs if not conditions.is_conditions_run(r)])
        made = {c.text: c for c in conditions.conditions_claims(state.planned, dataset=plan.dataset)}
        unknown = [t for t in plan.margins if t not in made]
        if unknown:
            raise ValueError(f"{plan.path}: the claim '{unknown[0]}' is not one of Tab. VII's ({'; '.join(made)})")
        rows: dict[str, list[Run]] = defaultdict(list)
        for r in state.planned:
            rows[conditions.row_label(r)].append(r)
        where = _where(state.planned) or (os.path.relpath(plan.path.parent),)
        exploratory = ", ".join(
            sorted(f"{conditions.row_label(r)} seed {conditions.seed_of(r)}" for r in state.exploratory)
        )
        claims = []
        for text in plan.margins:
            c = made[text]
            if c.missing and state.complete:
                raise ValueError(
                    f"{plan.path}: every planned run is evaluated but the claim '{text}' cannot be "
                    f"formed: {'; '.join(c.missing)}"
                )
            tests = [
                Test(t.label, conditions.comparison_of(t, PLACE_BOOTSTRAP if t.b is not None else 0)) for t in c.tests
            ]
            pending = state.pending + "".join(f"; {m} evaluated yet" for m in c.missing) if state.pending else ""
            claims.append(
                Claim(
                    text,
                    c.paper,
                    c.rule,
                    tests,
                    where,
                    plan.budget,
                    len(plan.seeds),
                    context=_conditions_context(c, rows),
                    exploratory=exploratory,
                    pending=pending,
                    table=conditions.PLAN_TABLE,
                )
            )
        judge(claims, f"{TAB_VII}, {plan.budget}")
        out.setdefault(plan.dataset, []).extend(claims)
    return out


# --------------------------------------------------------------------------- verdicts


def claim_p(claim: Claim) -> tuple[float, str]:
    """(p-value, direction) of a claim from its tests, one p-value per claim in the family.

    One difference (BEATS, POSITIVE): its p and sign. BEST: an intersection-union test, the largest p when every
    difference is positive (rejecting it resolves all), else the smallest p of a negative difference times the
    number of tests (Bonferroni within the claim: some member beats the reference). ALIKE: the largest TOST p
    (every pair within the margin) or the smallest beyond-the-margin p times the number of pairs, whichever is
    smaller (the two reject disjoint sets of outcomes). OPPOSITE: the larger of the two splits' p-values, with
    whether their means have opposite signs."""
    cs = [t.comparison for t in claim.tests]
    if not cs or any(c is None or c.p_value != c.p_value for c in cs):
        return math.nan, ""
    k = len(cs)
    if claim.rule in (BEATS, POSITIVE):
        return cs[0].p_value, "+" if cs[0].diff > 0 else "-"
    if claim.rule == BEST:
        if all(c.diff > 0 for c in cs):
            return max(c.p_value for c in cs), "+"
        return min(1.0, k * min(c.p_value for c in cs if c.diff <= 0)), "-"
    if claim.rule == ALIKE:
        inside = max(c.equivalence for c in cs)
        beyond = min(1.0, k * min(c.nonequivalence for c in cs))
        return (inside, "alike") if inside <= beyond else (beyond, "beyond")
    if claim.rule == OPPOSITE:
        return max(c.p_value for c in cs), "opposite" if cs[0].diff * cs[1].diff < 0 else "same"
    raise ValueError(f"unknown claim rule {claim.rule!r}")


def _decide(claim: Claim, alpha: float = ALPHA) -> str:
    """The verdict of a claim from its Holm-adjusted p-value and direction (the module docstring's rules)."""
    if not claim.adjusted < alpha:
        return UNRESOLVED
    d = claim.direction
    if claim.rule in (BEATS, BEST):
        return HOLDS if d == "+" else FAILS
    if claim.rule == ALIKE:
        return EQUIVALENT if d == "alike" else FAILS
    if claim.rule == POSITIVE:
        if d == "-":
            claim.extra = "3D (PC) overfits more: the diagnostic names 3D, not RGB as in the paper"
        return HOLDS if d == "+" else FAILS
    if d == "same":
        claim.extra = "the same sign on both splits: one modality is harder throughout, none overfits more"
        return FAILS
    claim.extra = "dominating: " + (
        "RGB (as in the paper)" if claim.tests[0].comparison.diff < 0 else "3D (PC), not RGB as in the paper"
    )
    return HOLDS


def _test_text(t: Test, planned: int | None, verdict: str, interim: bool) -> str:
    if t.comparison is None:
        return f"{t.label}: {t.error}"
    c = t.comparison
    if c.n_seeds < 2:
        return f"{t.label}: {c.diff:+.1f} from 1 seed (no interval)"
    text = f"{t.label} {c.diff:+.1f} [{c.low:+.1f}, {c.high:+.1f}], {format_p(c.p_value)}"
    if c.margin is not None:
        text += f", TOST ±{c.margin:g} {format_p(c.equivalence)}, beyond ±{c.margin:g} {format_p(c.nonequivalence)}"
    text += f"; same sign {c.same_sign}/{c.n_seeds}"
    if c.bootstrap_se:
        text += f"; place-bootstrap SE per seed {min(c.bootstrap_se):.1f}–{max(c.bootstrap_se):.1f}"
    if verdict in (UNRESOLVED, PENDING) and c.place_se == c.place_se:
        s = planned or c.n_seeds
        text += f"; MDE at {s} seeds {c.mde(s):.1f}"
        if c.margin is not None:
            text += f", smallest margin TOST shows at {s} seeds {c.equivalence_margin(s):.1f}"
    return text


def judge(claims: list[Claim], family: str, alpha: float = ALPHA) -> None:
    """Holm over the claims that are not pending (one family, one p-value per claim: `claim_p`), then each claim's
    verdict and evidence, in place."""
    judged = [c for c in claims if not c.pending]
    for c in judged:
        c.p_value, c.direction = claim_p(c)
    for c, adj in zip(judged, holm([c.p_value for c in judged])):
        c.adjusted = adj
    named = f"{family} ({sum(1 for c in judged if c.p_value == c.p_value)} claims)"
    for c in claims:
        c.family = "" if c.pending else named
        c.verdict = PENDING if c.pending else _decide(c, alpha)
        parts = [c.context] if c.context else []
        parts += [_test_text(t, c.planned_seeds, c.verdict, bool(c.pending)) for t in c.tests]
        if not c.pending and c.p_value == c.p_value:
            combined = f"claim {format_p(c.p_value)}, " if len(c.tests) > 1 else ""
            parts.append(f"{combined}Holm {format_p(c.adjusted)}")
        if c.extra and not c.pending:
            parts.append(c.extra)
        if c.pending:
            parts.insert(0, f"{c.pending}; interim numbers, no verdict" if c.tests else c.pending)
        if c.exploratory:
            parts.append(f"exploratory, not in the verdict: {c.exploratory}")
        c.evidence = "; ".join(p for p in parts if p)


# --------------------------------------------------------------------------- tables of one dataset


def _exploratory_text(table: str, runs: list[Run]) -> str:
    by_row: dict[str, list[int]] = defaultdict(list)
    for r in runs:
        by_row[row_of(table, r)].append(int(r.seed) if r.seed is not None else 0)
    return ", ".join(
        f"{row} seed{'s' if len(s) > 1 else ''} {', '.join(map(str, sorted(s)))}" for row, s in sorted(by_row.items())
    )


def check_claims(
    tables: Mapping[str, list[Run]], baselines: list[Run], plans: Iterable[Plan] = (), procedure: Choice | None = None
) -> list[Claim]:
    """Every claim whose table is among ``tables`` (table name -> learned runs of one dataset), judged: Holm over
    the claims of one table at one budget (`judge`), ordered by budget and table.

    ``plans``: the plans of these tables (`minklocpp.reporting.plans`); a planned table is judged on its
    planned runs, an arm ``from`` another table with that table's runs. A plan's claim that no runs form yet is
    listed as pending. ``procedure``: the paper's procedure's choice (`procedure.procedure_choice`, whose tuning
    runs may be of another dataset); None: computed from ``tables`` and ``plans``.
    """
    plans = list(plans)
    plan_of = {p.table: p for p in plans}
    tables = with_sources(shared_rows_by_budget({**{t: [] for t in plan_of}, **tables}), plans)
    if procedure is None and TRAIN_TABLE in plan_of:
        procedure = choice_of({(t, plan_of[t].dataset if t in plan_of else ""): rs for t, rs in tables.items()}, plans)
    out: list[Claim] = []
    for name, runs in tables.items():
        fn = _builder(name)
        plan = plan_of.get(name)
        if fn is None or (not runs and plan is None):
            continue
        planned, exploratory = plan.split(runs) if plan else (runs, [])

        def margin(text_of: Callable[[float], str], default: float, plan: Plan | None = plan) -> float:
            """The margin the plan states for the claim worded by ``text_of`` (``default`` without a plan)."""
            if plan is None:
                return default
            return next((m for t, m in plan.margins.items() if m is not None and text_of(m) == t), default)

        made = (
            fn(planned, baselines, margin)
            if fn is _modality_claims
            else fn(planned, margin, procedure)
            if fn is _procedure_claims
            else fn(planned, margin)
        )
        budget = plan.budget if plan else epochs_label(runs)
        for c in made:
            c.budget = budget
            c.table = name.removesuffix(CONVERGED)
            if plan is not None:
                if c.text not in plan.margins:
                    raise ValueError(
                        f"{plan.path}: the claim '{c.text}' of table '{name}' is not among the plan's claims"
                    )
                c.planned_seeds = len(plan.seeds)
                if not plan.complete:
                    why = f"; {c.pending.removeprefix('pending: ')}" if c.pending else ""
                    c.pending = f"pending: {plan.progress}{why}"
            if exploratory:
                c.exploratory = _exploratory_text(name, exploratory)
        if plan is not None:
            missing = [t for t in plan.margins if t not in {c.text for c in made}]
            if missing and plan.complete:
                raise ValueError(
                    f"{plan.path}: the plan is done but its claim '{missing[0]}' cannot be formed from its runs"
                )
            for text in missing:
                out.append(
                    Claim(
                        text,
                        PAPER.get(text, ""),
                        BEATS,
                        [],
                        (os.path.relpath(plan.path.parent),),
                        budget,
                        len(plan.seeds),
                        pending=f"pending: {plan.progress}",
                        table=name.removesuffix(CONVERGED),
                    )
                )
        out += made
    order = {t: i for i, t in enumerate(FAMILY)}
    out.sort(key=lambda c: (_budget_order(c.budget), order.get(c.table, len(order))))
    for budget in sorted({c.budget for c in out}, key=_budget_order):
        for table, name in FAMILY.items():
            judge([c for c in out if c.budget == budget and c.table == table], f"{name}, {budget}")
    return out


def _budget_order(budget: str) -> tuple[int, str]:
    return (1 if "converged" in budget else 0, budget)


def claims_table(claims: list[Claim]) -> str:
    """Markdown: claim, the paper's numbers, verdict, the suite's evidence, the run folders (one budget)."""
    rows = [
        [
            c.text,
            c.paper,
            _verdict_cell(c),
            _same_sign(c),
            c.family or "—",
            c.evidence,
            ", ".join(f"`{p}`" for p in c.runs),
        ]
        for c in claims
    ]
    note = (
        "Family: the claims whose p-values Holm's correction adjusts together (one table at one budget). "
        + "Evidence: AR@1 mean ± std [95 % CI] over seeds of each arm; each test: the difference A − B in AR@1 "
        "points, its 95 % t-interval over seeds (seeds × places, docs/statistics.md), p-value and Holm-adjusted p "
        "over the family, in how many seeds the difference has the mean's sign (also the column same sign), the "
        "place-clustered bootstrap SE of each seed's difference (a diagnostic) and, for a claim not resolved, the "
        "minimal detectable effect (MDE: 80 % power, α = 0.05) at the planned seeds; for a tie claim also the "
        "smallest equivalence margin TOST would show there with 80 % power if there were no difference (margin ≥)."
    )
    return (
        _md(["claim (paper, Sec. IV)", "paper", "verdict", "same sign", "family (Holm)", "suite", "runs"], rows)
        + "\n\n"
        + note
    )


def _verdict_cell(c: Claim) -> str:
    """'**holds**', or '**not resolved** (MDE 14.5 at 3 seeds)': the largest minimal detectable effect of its tests
    (a claim of several tests is resolved only when all are) at the planned seeds; for a tie claim also the
    smallest equivalence margin TOST would show there ('**not resolved** (MDE 14.5, margin ≥ 12.0 at 3 seeds)');
    '**equivalent** (within ±3)' with the claim's margin."""
    if c.verdict == EQUIVALENT:
        margins = sorted({t.comparison.margin for t in c.tests if t.comparison is not None and t.comparison.margin})
        return f"**{c.verdict}** (within ±{margins[-1]:g})" if margins else f"**{c.verdict}**"
    if c.verdict != UNRESOLVED:
        return f"**{c.verdict}**"
    s = c.planned_seeds or max((t.comparison.n_seeds for t in c.tests if t.comparison), default=0)
    mdes = [m for m in (t.comparison.mde(s) for t in c.tests if t.comparison is not None) if m == m]
    if not mdes:
        return f"**{c.verdict}**"
    margins = [
        m
        for m in (
            t.comparison.equivalence_margin(s)
            for t in c.tests
            if t.comparison is not None and t.comparison.margin is not None
        )
        if m == m
    ]
    if c.rule == ALIKE and margins:
        return f"**{c.verdict}** (MDE {max(mdes):.1f}, margin ≥ {max(margins):.1f} at {s} seeds)"
    return f"**{c.verdict}** (MDE {max(mdes):.1f} at {s} seeds)"


def _same_sign(c: Claim) -> str:
    """'3/3' per test: in how many seeds the difference has the mean's sign."""
    cells = [f"{t.comparison.same_sign}/{t.comparison.n_seeds}" for t in c.tests if t.comparison is not None]
    return ", ".join(cells) or "—"


def summary_table(claims: list[Claim]) -> str:
    """Markdown: each claim's verdict at every budget side by side, flagged where the verdict depends on it."""
    budgets = sorted({c.budget for c in claims}, key=_budget_order)
    by_text: dict[str, dict[str, Claim]] = defaultdict(dict)
    for c in claims:
        by_text[c.text][c.budget] = c
    rows = []
    final = (HOLDS, FAILS, EQUIVALENT)
    for text, per in by_text.items():
        verdicts = [_summary_cell(per[b]) if b in per else "—" for b in budgets]
        decided = {v for v in verdicts if v in final}
        judged = [PENDING if v.startswith(PENDING) else v for v in verdicts if v != "—"]
        if PENDING in judged or len(judged) < 2:
            flag = "—"
        elif len(decided) > 1:
            flag = "**yes**"
        elif decided and all(v in final for v in judged):
            flag = "no"
        elif decided:
            flag = "resolved only at " + ", ".join(b for b, v in zip(budgets, verdicts) if v in final)
        else:
            flag = "no (resolved at none)"
        paper = next(iter(per.values())).paper
        rows.append([text, paper] + verdicts + [flag])
    note = (
        "Depends on the budget: yes when two budgets give different final verdicts (holds / does not hold / "
        "equivalent); no when every budget gives the same; resolved only at the budgets named; — while a budget's "
        "plan is pending or the claim has one budget."
    )
    return _md(["claim", "paper"] + budgets + ["depends on the budget"], rows) + "\n\n" + note


def _summary_cell(c: Claim) -> str:
    """The verdict; for a pending claim with its plan's progress: 'pending (3 of 15 planned runs done)'."""
    if c.verdict == PENDING and c.pending:
        return f"{PENDING} ({c.pending.removeprefix('pending: ').split('; ')[0]})"
    return c.verdict


def claims_report(runs: list[Run], plans: list[Plan] | None = None) -> str:
    """Markdown: per dataset, the verdicts side by side per budget, then one claims table per budget (its Holm
    family), from the ablation runs and the baselines among ``runs``, and Tab. VII's from its conditions runs
    (`conditions_verdicts`); ``plans``: default `find_plans(runs)`."""
    plans = find_plans(runs) if plans is None else plans
    baselines = latest_per_baseline([r for r in runs if is_baseline(r)])
    by_dataset: dict[str, dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        table = (r.config.get("ablation") or {}).get("table")
        if not is_baseline(r) and table and _builder(table):
            by_dataset[r.results.get("dataset", "")][table].append(r)
    for p in plans:
        if p.dataset in by_dataset:
            by_dataset[p.dataset].setdefault(p.table, [])
    flat = planned_tables({(t, d): rs for d, ts in by_dataset.items() for t, rs in ts.items()}, plans)
    procedure = choice_of(flat, plans) if any(p.table == TRAIN_TABLE for p in plans) else None
    tab7 = conditions_verdicts(runs, plans)
    parts = []
    for dataset in sorted(by_dataset) + sorted(set(tab7) - set(by_dataset)):
        tables = by_dataset.get(dataset, {})
        queries = {
            res["num_queries"]
            for rs in tables.values()
            for r in rs
            for res in r.results.values()
            if isinstance(res, dict) and "num_queries" in res
        }
        floor = baselines_for(baselines, dataset, queries)
        claims = (
            check_claims(tables, floor, [p for p in plans if p.dataset == dataset], procedure) if tables else []
        ) + tab7.get(dataset, [])
        if not claims:
            parts.append(
                f"### The paper's claims — {dataset or 'unknown dataset'}\n\nno claim can be checked: each compares "
                "rows (modalities, loss weights, poolings, aggregations) not all run"
            )
            continue
        budgets = sorted({c.budget for c in claims}, key=_budget_order)
        body = [f"### The paper's claims — {dataset or 'unknown dataset'}", summary_table(claims)]
        for b in budgets:
            body += [f"#### {dataset}, {b}", claims_table([c for c in claims if c.budget == b])]
            if any(c.budget == b and c.table == conditions.PLAN_TABLE for c in claims):
                body.append(TAB_VII_NOTE)
        parts.append("\n\n".join(body))
    return (
        "\n\n".join(parts) + "\n"
        if parts
        else "no ablation runs (ablation.table: modality, loss_weights, pooling, aggregation)\n"
    )
