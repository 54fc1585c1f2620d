"""Tab. VII's claims in the claims table (`claims.conditions_verdicts`): the round's rule on hand-made conditions runs
whose seeds x places tables have no place part, so every p-value is the closed-form t over seeds; Holm over the
three; evaluated runs, not the plan's done lists (trained runs), decide when the verdicts leave "pending"."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from scipy import stats

from minklocpp.reporting.claims import claims_report, conditions_verdicts
from minklocpp.reporting.conditions import DAY_CLAIM, NIGHT_CLAIM, RAIN_CLAIM
from minklocpp.reporting.plans import find_plans
from minklocpp.reporting.runs import find_runs
from minklocpp.reporting.statistics import holm, minimal_detectable_effect

GROUPS = {"dry": ("dawn", "overcast", "day"), "rain": ("rain",), "night": ("night_headlights", "night_rain")}
GROUP_OF = {c: g for g, cs in GROUPS.items() for c in cs}
P = 10  # places; one query per place in every condition
SEEDS = (1, 2, 3, 4)
PRIMARY = {"RGB": "image", "3D": "cloud", "RGB + 3D": "fused"}
# per row and condition group, per seed: how many of the group's conditions localise each place's query (the hit
# pattern rotates over the conditions, so every place gets the same count: no place part, the t over seeds is exact)
LEVEL = {
    "RGB": {"dry": (1, 1, 1, 1), "rain": (1, 1, 1, 1), "night": (0, 0, 0, 0)},
    "3D": {"dry": (2, 2, 1, 2), "rain": (0, 0, 0, 0), "night": (2, 2, 1, 2)},
    "RGB + 3D": {"dry": (3, 2, 3, 3), "rain": (1, 1, 1, 1), "night": (2, 1, 2, 2)},
}


def _hits(row: str, seed: int, cond: str) -> str:
    group = GROUPS[GROUP_OF[cond]]
    k, level = group.index(cond), LEVEL[row][GROUP_OF[cond]][SEEDS.index(seed)]
    return "".join("1" if (p + k) % len(group) < level else "0" for p in range(P))


def _write(folder, row: str, seed: int, table: str = "modality_converged") -> None:
    conds = {
        c: {
            "runs": [f"run_{c}"],
            "group": "night" if GROUP_OF[c] == "night" else "day",
            "num_queries": P,
            "oracle": 100.0,
            "oracle_hits": "1" * P,
            "places": list(range(P)),
            "queries": [f"run_{c}/{i}" for i in range(P)],
        }
        for c in GROUP_OF
    }
    heads = {}
    for head in ("fused", "cloud", "image") if row == "RGB + 3D" else (PRIMARY[row],):
        heads[head] = {
            c: {
                "success": 100.0 * _hits(row, seed, c).count("1") / P,
                "recall_at_1": 100.0,
                "hits": _hits(row, seed, c),
                "recall_hits": "1" * P,
            }
            for c in GROUP_OF
        }
    doc = {
        "dataset": "synthetic_seasons",
        "primary": PRIMARY[row],
        PRIMARY[row]: {"ar1": 50.0, "ar1p": 60.0},
        "conditions": {
            "reference": "ref",
            "database": 100,
            "distance_m": 5.0,
            "angle_deg": 10.0,
            "recall_radius_m": 25.0,
            "place_m": 20.0,
            "poses": "true poses",
            "unlabelled": [],
            "conditions": conds,
            "heads": heads,
            "model": {"seed": seed, "checkpoint": "x", "table": table},
        },
    }
    run = folder / f"{PRIMARY[row]}_s{seed}_{table}"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"paths": {"root_dir": ".", "output_dir": "x"}}))
    (run / "results.json").write_text(json.dumps(doc))


def _plan(folder, done: dict[str, list[int]]) -> None:
    arms = [
        {"row": row, "overrides": "x", "from": {"table": "modality_converged", "row": row}, "done": done[row]}
        for row in PRIMARY
    ]
    plan = {
        "table": "conditions",
        "dataset": "synthetic_seasons",
        "budget": "converged (preset=converged)",
        "preset": "converged",
        "epochs": None,
        "seeds": list(SEEDS),
        "arms": arms,
        "claims": [{"text": t} for t in (DAY_CLAIM, RAIN_CLAIM, NIGHT_CLAIM)],
    }
    (folder / "plan.yaml").write_text(yaml.safe_dump(plan, allow_unicode=True))


def _verdicts(folder) -> dict:
    runs = find_runs([folder])
    return {c.text: c for c in conditions_verdicts(runs, find_plans(runs))["synthetic_seasons"]}


def _t_p(values: list[float]) -> float:
    return float(stats.ttest_1samp(values, 0.0).pvalue)


@pytest.fixture
def folder(tmp_path):
    folder = tmp_path / "conditions"
    for row in PRIMARY:
        for seed in SEEDS:
            _write(folder, row, seed)
    _plan(folder, {row: list(SEEDS) for row in PRIMARY})
    return folder


def test_tab_vii_verdicts_are_the_closed_form_t_with_holm_over_the_three(folder):
    claims = _verdicts(folder)
    assert list(claims) == [DAY_CLAIM, RAIN_CLAIM, NIGHT_CLAIM]
    lv = {row: {g: np.array(v, dtype=float) for g, v in levels.items()} for row, levels in LEVEL.items()}
    per_seed = {  # brute force: each test's per-seed difference from the hit patterns
        "RGB + 3D − RGB": 100 * (lv["RGB + 3D"]["dry"] - lv["RGB"]["dry"]) / 3,
        "RGB + 3D − 3D": 100 * (lv["RGB + 3D"]["dry"] - lv["3D"]["dry"]) / 3,
        "3D: other day conditions − rain": 100 * (lv["3D"]["dry"] / 3 - lv["3D"]["rain"]),
        "3D − RGB": 100 * (lv["3D"]["night"] - lv["RGB"]["night"]) / 2,
        "RGB + 3D − RGB night": 100 * (lv["RGB + 3D"]["night"] - lv["RGB"]["night"]) / 2,
    }
    tests = [t for c in claims.values() for t in c.tests]
    assert [t.label for t in tests] == [k.removesuffix(" night") for k in per_seed]
    for t, (label, d) in zip(tests, per_seed.items()):
        c = t.comparison
        assert c.n_seeds == 4 and np.allclose(c.per_seed, d), label
        assert c.place_se == pytest.approx(0.0, abs=1e-9), label  # no place part: the t over seeds
        assert c.p_value == pytest.approx(_t_p(list(d)), rel=1e-6), label
        half = stats.t.ppf(0.975, 3) * d.std(ddof=1) / 2
        assert (c.low, c.high) == pytest.approx((d.mean() - half, d.mean() + half), rel=1e-9), label
    # one p per claim: the intersection-union test of "best" is its largest p; Holm over the family of three
    ps = [
        max(_t_p(list(per_seed[k])) for k in ("RGB + 3D − RGB", "RGB + 3D − 3D")),
        _t_p(list(per_seed["3D: other day conditions − rain"])),
        max(_t_p(list(per_seed[k])) for k in ("3D − RGB", "RGB + 3D − RGB night")),
    ]
    for claim, p, adj in zip(claims.values(), ps, holm(ps)):
        assert claim.p_value == pytest.approx(p, rel=1e-6) and claim.adjusted == pytest.approx(adj, rel=1e-6)
        assert claim.family == "Tab. VII, converged (preset=converged) (3 claims)" and not claim.pending
    assert [c.verdict for c in claims.values()] == ["not resolved", "holds", "holds"]
    # "not resolved" prints its minimal detectable effect at the planned seeds, the largest of its tests'
    mde = max(
        minimal_detectable_effect(float(per_seed[k].std(ddof=1)), 0.0, 4, P)
        for k in ("RGB + 3D − RGB", "RGB + 3D − 3D")
    )
    sd = per_seed["RGB + 3D − 3D"].std(ddof=1)
    assert mde == pytest.approx((stats.t.ppf(0.975, 3) + stats.t.ppf(0.8, 3)) * sd / 2)  # no place part
    text = claims_report(find_runs([folder]))
    assert f"| **not resolved** (MDE {mde:.1f} at 4 seeds) |" in text
    assert "### The paper's claims — synthetic_seasons" in text and "| converged (preset=converged) |" in text
    assert f"Holm p = {holm(ps)[1]:.3f}" in text and "p = 0.000" not in text


def test_trained_but_not_evaluated_runs_keep_the_verdicts_pending(folder):
    for seed in (4,):  # RGB + 3D seed 4 trained (in done), never evaluated
        (folder / f"fused_s{seed}_modality_converged" / "results.json").unlink()
    claims = _verdicts(folder)
    for c in claims.values():
        assert c.verdict == "pending" and c.family == "" and math.isnan(c.adjusted)
        assert c.pending.startswith(
            "pending: 11 of 12 planned runs evaluated; trained, not yet evaluated here: RGB + 3D seed 4"
        )
    assert claims[RAIN_CLAIM].tests[0].comparison.n_seeds == 4  # interim numbers, outside the family
    text = claims_report(find_runs([folder]))
    assert "| pending (11 of 12 planned runs evaluated) |" in text
    # a row none of whose runs is evaluated: still pending, named, no error
    for seed in (1, 2, 3):
        (folder / f"fused_s{seed}_modality_converged" / "results.json").unlink()
    claims = _verdicts(folder)
    assert all(c.verdict == "pending" for c in claims.values())
    assert claims[DAY_CLAIM].pending.endswith("; no RGB + 3D runs evaluated yet")
    assert [t.label for t in claims[NIGHT_CLAIM].tests] == ["3D − RGB"]


def test_runs_beyond_the_plan_are_exploratory_and_change_no_verdict(folder):
    before = {k: (c.p_value, c.verdict) for k, c in _verdicts(folder).items()}
    _write(folder, "RGB", 1, table="modality")  # a model of another table: not the arm's source
    (folder / "extra").mkdir()
    _write(folder / "extra", "3D", 1)  # a second evaluation of a planned run would be refused
    with pytest.raises(ValueError, match="plan.yaml: arm '3D' seed 1 is evaluated twice"):
        _verdicts(folder)
    for p in sorted((folder / "extra").rglob("*"), reverse=True):
        p.unlink() if p.is_file() else p.rmdir()
    (folder / "extra").rmdir()
    claims = _verdicts(folder)
    assert {k: (c.p_value, c.verdict) for k, c in claims.items()} == before
    assert all(c.exploratory == "RGB seed 1" for c in claims.values())


def _source(folder, row: str, seed: int, checkpoint: str) -> None:
    """A training run of the arm's source table as archived there (its results name the checkpoint it tested)."""
    run = folder / f"{PRIMARY[row]}_s{seed}"
    (run / ".hydra").mkdir(parents=True)
    config = {
        "paths": {"root_dir": ".", "output_dir": "x"},
        "seed": seed,
        "ablation": {"table": "modality_converged"},
        "modality": {"name": {"RGB": "image", "3D": "cloud", "RGB + 3D": "multimodal"}[row]},
    }
    (run / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    (run / "results.json").write_text(json.dumps({"dataset": "synthetic", "checkpoint": f"checkpoints/{checkpoint}"}))


def test_an_evaluation_of_a_checkpoint_its_source_run_has_replaced_does_not_count(folder, tmp_path):
    sources = tmp_path / "modality_converged"
    _source(sources, "RGB", 2, "x")  # the hand-made evaluations loaded checkpoint "x": current
    _source(sources, "3D", 3, "epoch071-val_ar1_70.00.ckpt")  # trained longer since its evaluation
    runs = find_runs([folder, sources])
    (claims,) = conditions_verdicts(runs, find_plans(find_runs([folder]))).values()
    assert all(c.verdict == "pending" for c in claims)
    assert claims[0].pending == (
        "pending: 11 of 12 planned runs evaluated; trained, not yet evaluated here: 3D seed 3 "
        "(trained longer since its evaluation)"
    )
    assert claims[1].tests[0].comparison.n_seeds == 3  # the stale seed is in no interim number either


def test_the_rain_claim_pairs_conditions_by_the_places_both_visit(folder):
    """Rain and the other day conditions are different visits: where they visit different places, the per-seed
    difference is the mean over the places rain and at least one other day condition visit (brute force)."""
    shift = {"dawn": 5, "overcast": 0, "day": 2, "rain": 3}  # each condition visits places shift .. shift + 9
    for run in folder.glob("cloud_s*"):
        doc = json.loads((run / "results.json").read_text())
        for c, k in shift.items():
            doc["conditions"]["conditions"][c]["places"] = list(range(k, k + P))
        (run / "results.json").write_text(json.dumps(doc))
    (t,) = _verdicts(folder)[RAIN_CLAIM].tests
    for seed in SEEDS:
        rows = []
        for place in range(shift["rain"], shift["rain"] + P):  # every rain place has a dry visit here
            dry = [_hits("3D", seed, c)[place - shift[c]] == "1" for c in GROUPS["dry"] if 0 <= place - shift[c] < P]
            rows.append(100.0 * (np.mean(dry) - (_hits("3D", seed, "rain")[place - shift["rain"]] == "1")))
        assert t.comparison.per_seed[SEEDS.index(seed)] == pytest.approx(np.mean(rows))


def test_rows_without_a_common_seed_yet_give_no_interval_not_an_error():
    """A plan in progress whose rows hold different seeds so far (one seed re-evaluated after training longer):
    the paired test has nothing to pair, so it is not resolved, with no interval, and the claim stays pending."""
    from minklocpp.reporting.conditions import PairedTest, comparison_of
    from minklocpp.reporting.statistics import NOT_RESOLVED, Hits

    hits = Hits({(0, 0): np.array([True, False])})
    c = comparison_of(PairedTest("RGB + 3D − RGB", {1: hits}, {2: hits}, {}, None, ("day",)))
    assert c.verdict == NOT_RESOLVED and c.n_seeds == 0 and math.isnan(c.diff) and math.isnan(c.p_value)
