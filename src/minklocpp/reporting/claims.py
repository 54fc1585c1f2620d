"""The paper's claims (Section IV, the ablation study) checked against the suite's runs.

Each claim is one row: *holds*, *does not hold* or *not resolved*, with the suite's numbers and the run
directories they came from. Comparisons of AR@1 are paired bootstraps over seeds and queries
(`minklocpp.reporting.statistics.paired_bootstrap`); a claim "A beats B" holds when A is resolved
better, does not hold when A is resolved worse, and is not resolved otherwise. "X is the best of a
group" holds when X is resolved better than every other member and does not hold when any member is
resolved better than X. The dominating-modality claim reads the active-triplet gaps of the
diagnostics and their Student-t intervals over seeds.

The runs are those of the ablation sweeps (``ablation.table`` in their config: modality, loss_weights,
pooling, aggregation), of one dataset; training-free baselines (``src/baseline.py``) of the same test
set give the floor rows.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass

from minklocpp.reporting.comparisons import ar1_summary, compare
from minklocpp.reporting.report import (
    MODALITY_LABEL, _fusion, _md, _pooling, baseline_name, baselines_for, best_baselines, by_loss_weights, is_baseline, latest_per_baseline, shared_rows,
    by_recipe, epochs_label,
)
from minklocpp.reporting.runs import Run
from minklocpp.reporting.statistics import BETTER, WORSE, summarize

HOLDS, FAILS, UNRESOLVED = "holds", "does not hold", "not resolved"
PRIMARY_HEAD = {"image": "image", "cloud": "cloud", "multimodal": "fused"}


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and the suite's verdict on it."""

    text: str
    paper: str
    verdict: str
    evidence: str
    runs: tuple[str, ...]


def _where(runs: Iterable[Run]) -> tuple[str, ...]:
    """The folders holding the runs (a multirun folder rather than each of its jobs)."""
    out = set()
    for r in runs:
        parent = r.path.parent if (r.path.parent / "multirun.yaml").is_file() else r.path
        out.add(os.path.relpath(parent))
    return tuple(sorted(out))


def _beats(a_label: str, a: list[Run], a_head: str, b_label: str, b: list[Run] | Run, b_head: str) -> tuple[str, str]:
    """(verdict, evidence) of the claim "A beats B"."""
    try:
        c = compare(a, a_head, b, b_head)
    except ValueError as e:
        return UNRESOLVED, str(e)
    verdict = HOLDS if c.verdict == BETTER else FAILS if c.verdict == WORSE else UNRESOLVED
    b_sum = ar1_summary([b] if isinstance(b, Run) else b, b_head)
    return verdict, f"{a_label} {ar1_summary(a, a_head)} vs {b_label} {b_sum}: {c}"


def _best_of(label: str, group: Mapping[str, list[Run]], head_of: Callable[[list[Run]], str]) -> tuple[str, str]:
    """(verdict, evidence) of the claim "``label`` is the best member of ``group``"."""
    ref = group[label]
    verdicts, lines = [], [f"{label} {ar1_summary(ref, head_of(ref))}"]
    for other, runs in group.items():
        if other == label:
            continue
        try:
            c = compare(ref, head_of(ref), runs, head_of(runs))
        except ValueError as e:
            verdicts.append(UNRESOLVED)
            lines.append(f"vs {other}: {e}")
            continue
        verdicts.append(c.verdict)
        lines.append(f"vs {other} {ar1_summary(runs, head_of(runs))}: {c}")
    if not verdicts:
        return UNRESOLVED, "no other member was run"
    verdict = FAILS if WORSE in verdicts else HOLDS if all(v == BETTER for v in verdicts) else UNRESOLVED
    return verdict, "; ".join(lines)


def _modality_claims(runs: list[Run], baselines: list[Run]) -> list[Claim]:
    groups: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        groups[r.config.modality.name].append(r)
    out = []
    for a, b, text, paper in (
        ("multimodal", "cloud", "RGB + 3D beats 3D only", "96.7 vs 94.5 AR@1 (Tab. IV)"),
        ("multimodal", "image", "RGB + 3D beats RGB only", "96.7 vs 86.8 AR@1 (Tab. IV)"),
        ("cloud", "image", "3D only beats RGB only", "94.5 vs 86.8 AR@1 (Tab. IV)"),
    ):
        if a in groups and b in groups:
            verdict, evidence = _beats(MODALITY_LABEL[a], groups[a], PRIMARY_HEAD[a], MODALITY_LABEL[b], groups[b], PRIMARY_HEAD[b])
            out.append(Claim(text, paper, verdict, evidence, _where(groups[a] + groups[b])))
    best = best_baselines(baselines)
    for modality, head in PRIMARY_HEAD.items():
        if modality in groups and head in best:
            b = best[head]
            verdict, evidence = _beats(MODALITY_LABEL[modality], groups[modality], head, baseline_name(b), b, head)
            out.append(Claim(f"the learned {head} descriptor beats the best training-free one ({baseline_name(b)})",
                             "— (the suite's floor)", verdict, evidence, _where(groups[modality] + [b])))
    return out


def _loss_weight_claims(runs: list[Run]) -> list[Claim]:
    groups = by_loss_weights(runs)
    out = []
    if (0.5, 0.0) in groups and (0.0, 0.0) in groups:
        verdict, evidence = _beats("α = 0.5, β = 0", groups[(0.5, 0.0)], "fused", "α = β = 0", groups[(0.0, 0.0)], "fused")
        out.append(Claim("the multi-head loss helps: α = 0.5, β = 0 beats the fused loss alone (α = β = 0)",
                         "96.7 vs 94.4 AR@1 (Tab. III)", verdict, evidence, _where(groups[(0.5, 0.0)] + groups[(0.0, 0.0)])))
    if (0.0, 0.0) in groups:
        out.append(_dominating_claim(groups[(0.0, 0.0)]))
        out.append(_overfitting_gap_claim(groups[(0.0, 0.0)]))
    return out


def _gap(run: Run, split: str) -> float | None:
    """Active triplets (% of mined) image minus cloud at the end of training, from the diagnostics."""
    final = ((run.diagnostics or {}).get("final") or {}).get(split) or {}
    if final.get("image") is None or final.get("cloud") is None:
        return None
    return 100.0 * (float(final["image"]) - float(final["cloud"]))


def _dominating_claim(runs: list[Run]) -> Claim:
    train, val = summarize(_gap(r, "train") for r in runs), summarize(_gap(r, "val") for r in runs)
    text = ("with the fused loss alone (α = β = 0) one modality dominates: fewer active triplets than the other "
            "on training data, more on validation data")
    paper = "RGB dominates: RGB − PC = −52 (train), +24 (val) (Tab. III)"
    evidence = f"RGB − PC active triplets, train {train}, val {val} (mean ± std [95 % CI], points)"
    if train.n < 2 or val.n < 2:
        return Claim(text, paper, UNRESOLVED, evidence + "; fewer than 2 runs with diagnostics", _where(runs))
    sign = {name: (1 if s.low > 0 else -1 if s.high < 0 else 0) for name, s in (("train", train), ("val", val))}
    if sign["train"] == 0 or sign["val"] == 0:
        verdict = UNRESOLVED
    elif sign["train"] == sign["val"]:
        verdict = FAILS
        evidence += "; the same sign on both splits: one modality is harder throughout, none overfits more"
    else:
        verdict = HOLDS
        evidence += "; dominating: " + ("RGB (as in the paper)" if sign["train"] < 0 else "3D (PC), not RGB as in the paper")
    return Claim(text, paper, verdict, evidence, _where(runs))


def _overfitting_gap(run: Run) -> float | None:
    """RGB's overfitting gap (val minus train active triplets) minus 3D's, points; the suite's diagnostic
    names the modality with the larger gap as the dominating one."""
    train, val = _gap(run, "train"), _gap(run, "val")
    return None if train is None or val is None else val - train


def _overfitting_gap_claim(runs: list[Run]) -> Claim:
    gap = summarize(_overfitting_gap(r) for r in runs)
    text = ("with the fused loss alone (α = β = 0) the active-triplet gap names RGB as the dominating modality: "
            "its overfitting gap (val − train active triplets) exceeds 3D's")
    paper = "RGB gap − PC gap = +24 − (−52) = +76 points (Tab. III)"
    evidence = f"RGB gap − PC gap {gap} (mean ± std [95 % CI], points)"
    if gap.n < 2:
        return Claim(text, paper, UNRESOLVED, evidence + "; fewer than 2 runs with diagnostics", _where(runs))
    if gap.low > 0:
        verdict = HOLDS
    elif gap.high < 0:
        verdict, evidence = FAILS, evidence + "; 3D (PC) overfits more: the diagnostic names 3D, not RGB as in the paper"
    else:
        verdict = UNRESOLVED
    return Claim(text, paper, verdict, evidence, _where(runs))


def _pooling_claims(runs: list[Run]) -> list[Claim]:
    out = []
    for modality, label, paper in (
        ("cloud", "3D", "GeM 94.5; MAC 91.6, NetVLAD-CG 89.8, NetVLAD 89.2, SPoC 86.7 AR@1 (Tab. V)"),
        ("image", "RGB", "GeM 86.8; MAC, NetVLAD 86.9, NetVLAD-CG 86.1, SPoC 76.9 AR@1 (Tab. V): all but SPoC alike"),
    ):
        group: dict[str, list[Run]] = defaultdict(list)
        for r in runs:
            if r.config.modality.name == modality:
                group[_pooling(r)].append(r)
        if "GeM" in group:
            verdict, evidence = _best_of("GeM", group, lambda _: PRIMARY_HEAD[modality])
            out.append(Claim(f"GeM is the best {label} pooling", paper, verdict, evidence, _where(sum(group.values(), []))))
    return out


def _aggregation_claims(runs: list[Run]) -> list[Claim]:
    group: dict[str, list[Run]] = defaultdict(list)
    for r in runs:
        kind, head = _fusion(r)
        group[kind if head == "-" else f"{kind} + {head}"].append(r)
    out = []
    if "Concatenation" in group:
        verdict, evidence = _best_of("Concatenation", group, lambda _: "fused")
        out.append(Claim("plain concatenation is the best aggregation", "96.7 (addition 96.7; + FC 87.8 / 90.7, + MLP 86.6 / 85.0) (Tab. VI)",
                         verdict, evidence, _where(sum(group.values(), []))))
        heads = {k: v for k, v in group.items() if k in ("Concatenation", "Concatenation + FC", "Concatenation + MLP")}
        if len(heads) > 1:
            verdict, evidence = _best_of("Concatenation", heads, lambda _: "fused")
            out.append(Claim("an FC layer or an MLP after the concatenation does not help (it lowers AR@1)",
                             "96.7 → 87.8 (FC), 86.6 (MLP) (Tab. VI)", verdict, evidence, _where(sum(heads.values(), []))))
    return out


def _recipe_claims(runs: list[Run], budget: str = "") -> list[Claim]:
    """The follow-up's claims (MinkLoc3Dv2, ICPR 2022) and the question it raises for MinkLoc++: does the fusion
    still help on top of the v2 recipe? ``budget`` is appended to each claim's text (a table trained longer)."""
    groups = by_recipe(runs)
    out = []
    for a, b, a_label, b_label, a_head, b_head, paper in (
        (("cloud", True, True), ("cloud", False, False), "MinkLoc3Dv2", "MinkLoc3D", "cloud", "cloud", "96.3 vs 93.0 AR@1 on Oxford (the MinkLoc3Dv2 paper)"),
        (("multimodal", True, True), ("cloud", True, True), "MinkLoc++, v2 recipe", "MinkLoc3Dv2", "fused", "cloud", "— (not in either paper)"),
        (("multimodal", True, True), ("multimodal", False, False), "MinkLoc++, v2 recipe", "MinkLoc++", "fused", "fused", "— (not in either paper)"),
    ):
        if groups.get(a) and groups.get(b):
            verdict, evidence = _beats(a_label, groups[a], a_head, b_label, groups[b], b_head)
            out.append(Claim(f"{a_label} beats {b_label}{budget}", paper, verdict, evidence, _where(groups[a] + groups[b])))
    return out


def _converged_recipe_claims(runs: list[Run]) -> list[Claim]:
    """The recipe claims on the runs of the longer table (preset=converged), suffixed with the epochs they recorded."""
    return _recipe_claims(runs, budget=f", {epochs_label(runs)}")


CLAIMS: dict[str, Callable[..., list[Claim]]] = {
    "modality": _modality_claims,
    "loss_weights": _loss_weight_claims,
    "pooling": _pooling_claims,
    "aggregation": _aggregation_claims,
    "recipes": _recipe_claims,
    "recipes_converged": _converged_recipe_claims,
}


def check_claims(tables: Mapping[str, list[Run]], baselines: list[Run]) -> list[Claim]:
    """Every claim whose table is among ``tables`` (table name -> learned runs of one dataset)."""
    tables = shared_rows(tables)
    out: list[Claim] = []
    for name, fn in CLAIMS.items():
        if name in tables:
            out += fn(tables[name], baselines) if name == "modality" else fn(tables[name])
    return out


def claims_table(claims: list[Claim]) -> str:
    """Markdown: claim, the paper's numbers, verdict, the suite's evidence, the run folders."""
    rows = [[c.text, c.paper, f"**{c.verdict}**", c.evidence, ", ".join(f"`{p}`" for p in c.runs)] for c in claims]
    note = ("Evidence: AR@1 mean ± std [95 % CI] (runs); differences A − B in AR@1 points with the 95 % CI of a paired "
            "bootstrap over seeds and queries, its p-value, and the verdict (resolved only with ≥ 2 seeds and a CI "
            "that excludes 0).")
    return _md(["claim (paper, Sec. IV)", "paper", "verdict", "suite", "runs"], rows) + "\n\n" + note


def claims_report(runs: list[Run]) -> str:
    """Markdown: one claims table per dataset, from the ablation runs and the baselines among ``runs``."""
    baselines = latest_per_baseline([r for r in runs if is_baseline(r)])
    by_dataset: dict[str, dict[str, list[Run]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        table = (r.config.get("ablation") or {}).get("table")
        if not is_baseline(r) and table in CLAIMS:
            by_dataset[r.results.get("dataset", "")][table].append(r)
    parts = []
    for dataset, tables in sorted(by_dataset.items()):
        queries = {res["num_queries"] for rs in tables.values() for r in rs for res in r.results.values()
                   if isinstance(res, dict) and "num_queries" in res}
        claims = check_claims(tables, baselines_for(baselines, dataset, queries))
        body = claims_table(claims) if claims else (
            "no claim can be checked: each compares rows (modalities, loss weights, poolings, aggregations) not all run")
        parts.append(f"### The paper's claims — {dataset or 'unknown dataset'}\n\n{body}")
    return "\n\n".join(parts) + "\n" if parts else "no ablation runs (ablation.table: modality, loss_weights, pooling, aggregation)\n"
