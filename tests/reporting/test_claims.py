"""The claims table on hand-made runs whose verdicts are known."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy import stats

from minklocpp.reporting.claims import EQUIVALENT, FAILS, HOLDS, UNRESOLVED, check_claims, claims_table
from minklocpp.reporting.runs import Run

QUERIES = 60
POOL = {
    "GeM": "minklocpp.models.pooling.GeM",
    "MAC": "minklocpp.models.pooling.MAC",
    "SPoC": "minklocpp.models.pooling.SPoC",
}


def _bits(rate: float, seed: int) -> str:
    """One pair's hits: the first round(rate * QUERIES) queries hit, shuffled per seed."""
    hits = np.arange(QUERIES) < round(rate * QUERIES)
    return "".join("1" if h else "0" for h in np.random.default_rng(seed).permutation(hits))


def _head(rate: float, seed: int) -> dict:
    rows = [[None, _bits(rate, seed)], [_bits(rate, seed + 100), None]]
    return {"ar1": 100 * rate, "ar1p": 100 * rate, "num_queries": 2 * QUERIES, "pair_top1": rows}


def _run(
    name: str,
    seed: int,
    rates: dict[str, float],
    modality: str = "multimodal",
    alpha: float = 0.5,
    beta: float = 0.0,
    pooling: str = "GeM",
    fusion: str = "ConcatFusion",
    head: str | None = None,
    gaps: tuple[float, float] | None = None,
) -> Run:
    cfg = OmegaConf.create(
        {
            "seed": seed,
            "modality": {"name": modality},
            "loss": {"alpha": alpha, "beta": beta},
            "trainer": {"max_epochs": 12},
            "data": {"name": "synthetic", "loader": {"max_points": 1024}},
            "model": {
                "cloud": {"pooling": {"_target_": POOL[pooling]}},
                "image": {"pooling": {"_target_": POOL[pooling]}},
                "fusion": {
                    "_target_": f"minklocpp.models.fusion.{fusion}",
                    "head": None if head is None else {"_target_": f"x.{head}"},
                },
            },
        }
    )
    results = {"dataset": "synthetic", "primary": {"multimodal": "fused"}.get(modality, modality)}
    results.update({h: _head(r, seed) for h, r in rates.items()})
    diag = None
    if gaps is not None:  # (train, val) image minus cloud active fraction
        diag = {
            "final": {"train": {"cloud": 0.6, "image": 0.6 + gaps[0]}, "val": {"cloud": 0.6, "image": 0.6 + gaps[1]}}
        }
    return Run(Path(f"runs/{name}_s{seed}"), cfg, results, diag)


def _baseline(head: str, rate: float) -> Run:
    results = {
        "dataset": "synthetic",
        "primary": head,
        head: _head(rate, 7),
        "baseline": {"name": f"base_{head}", "params": {}},
    }
    return Run(Path(f"baseline/{head}"), OmegaConf.create({}), results)


def _by_text(claims):
    return {c.text: c for c in claims}


SEEDS = (1, 2, 3)


def test_modality_claims_hold_when_fused_wins_and_fail_when_it_loses():
    runs = (
        [_run("pp", s, {"fused": 0.9, "cloud": 0.6, "image": 0.5}) for s in SEEDS]
        + [_run("3d", s, {"cloud": 0.7}, modality="cloud") for s in SEEDS]
        + [_run("rgb", s, {"image": 0.4}, modality="image") for s in SEEDS]
    )
    claims = _by_text(check_claims({"modality": runs}, [_baseline("cloud", 0.3), _baseline("image", 0.45)]))
    assert claims["RGB + 3D beats 3D only"].verdict == HOLDS
    assert claims["RGB + 3D beats RGB only"].verdict == HOLDS
    assert claims["3D only beats RGB only"].verdict == HOLDS
    assert claims["the learned cloud descriptor beats the best training-free one (base_cloud)"].verdict == HOLDS
    assert (
        claims["the learned image descriptor beats the best training-free one (base_image)"].verdict == UNRESOLVED
    )  # 40 vs 45 on 60 queries
    assert "runs/pp_s1" in claims["RGB + 3D beats 3D only"].runs
    worse = [_run("pp", s, {"fused": 0.3}) for s in SEEDS] + [
        _run("3d", s, {"cloud": 0.7}, modality="cloud") for s in SEEDS
    ]
    assert _by_text(check_claims({"modality": worse}, []))["RGB + 3D beats 3D only"].verdict == FAILS


def test_a_claim_without_per_query_hits_is_not_resolved_and_says_why():
    runs = [_run("pp", s, {"fused": 0.9}) for s in SEEDS] + [
        _run("3d", s, {"cloud": 0.5}, modality="cloud") for s in SEEDS
    ]
    del runs[0].results["fused"]["pair_top1"]
    claim = _by_text(check_claims({"modality": runs}, []))["RGB + 3D beats 3D only"]
    assert claim.verdict == UNRESOLVED and "no per-query hits" in claim.evidence


@pytest.mark.parametrize(
    "gaps, verdict, named",
    [
        ([(-0.50, 0.24), (-0.45, 0.20), (-0.55, 0.30)], HOLDS, "RGB (as in the paper)"),
        ([(0.30, -0.20), (0.35, -0.25), (0.25, -0.15)], HOLDS, "3D (PC)"),
        ([(-0.30, -0.20), (-0.35, -0.25), (-0.25, -0.15)], FAILS, "same sign"),
        ([(-0.30, 0.20), (0.30, -0.20), (-0.05, 0.01)], UNRESOLVED, "RGB − PC"),
    ],
)
def test_dominating_modality_claim_reads_the_active_triplet_gaps(gaps, verdict, named):
    runs = [_run("a0", s, {"fused": 0.5}, alpha=0.0, gaps=g) for s, g in zip(SEEDS, gaps)]
    claim = next(c for c in check_claims({"loss_weights": runs}, []) if "dominates" in c.text)
    assert claim.verdict == verdict and named in claim.evidence


@pytest.mark.parametrize(
    "gaps, verdict",
    [
        # (train, val) RGB minus 3D active fractions; the claim reads val - train, in points
        ([(-0.50, 0.24), (-0.45, 0.20), (-0.55, 0.30)], HOLDS),  # +74, +65, +85
        ([(-0.30, -0.20), (-0.35, -0.24), (-0.25, -0.13)], HOLDS),  # same sign on both splits, RGB still overfits more
        ([(0.30, -0.20), (0.35, -0.25), (0.25, -0.15)], FAILS),  # 3D overfits more
        ([(-0.30, 0.20), (0.30, -0.20), (-0.05, 0.01)], UNRESOLVED),  # +50, -50, +6
    ],
)
def test_overfitting_gap_claim_names_rgb_only_when_its_gap_is_resolved_larger(gaps, verdict):
    runs = [_run("a0", s, {"fused": 0.5}, alpha=0.0, gaps=g) for s, g in zip(SEEDS, gaps)]
    claim = next(c for c in check_claims({"loss_weights": runs}, []) if "overfitting gap" in c.text)
    assert claim.verdict == verdict
    assert (verdict == FAILS) == ("names 3D" in claim.evidence)
    assert check_claims({"loss_weights": runs[:1]}, [])[-1].verdict == UNRESOLVED


def test_multi_head_loss_claim_compares_alpha_05_with_the_fused_loss_alone():
    runs = [_run("a0", s, {"fused": 0.5}, alpha=0.0) for s in SEEDS] + [
        _run("a5", s, {"fused": 0.8}, alpha=0.5) for s in SEEDS
    ]
    claim = next(c for c in check_claims({"loss_weights": runs}, []) if "multi-head" in c.text)
    assert claim.verdict == HOLDS


JITTER = {1: -1 / QUERIES, 2: 2 / QUERIES, 3: 0.0}  # seeds that differ by a query or two: a seed spread of ~2 points


def test_best_pooling_holds_only_when_gem_beats_every_other_and_fails_when_one_beats_it():
    def table(mac_rate: float) -> list[Run]:
        return (
            [_run("gem", s, {"cloud": 0.8}, modality="cloud") for s in SEEDS]
            + [_run("mac", s, {"cloud": mac_rate + JITTER[s]}, modality="cloud", pooling="MAC") for s in SEEDS]
            + [_run("spoc", s, {"cloud": 0.3 + JITTER[s]}, modality="cloud", pooling="SPoC") for s in SEEDS]
        )

    assert check_claims({"pooling": table(0.5)}, [])[0].verdict == HOLDS
    assert check_claims({"pooling": table(0.79)}, [])[0].verdict == UNRESOLVED
    assert check_claims({"pooling": table(0.95)}, [])[0].verdict == FAILS


def test_aggregation_claims_and_the_rendered_table():
    runs = (
        [_run("cat", s, {"fused": 0.8}) for s in SEEDS]
        + [_run("fc", s, {"fused": 0.5 + JITTER[s]}, head="FCHead") for s in SEEDS]
        + [_run("add", s, {"fused": 0.79 + JITTER[s]}, fusion="AddFusion") for s in SEEDS]
    )
    claims = _by_text(check_claims({"aggregation": runs}, []))
    alike = claims["concatenation and addition are alike: within ±3 AR@1"]
    assert alike.verdict == UNRESOLVED and "TOST ±3" in alike.evidence and "MDE at 3 seeds" in alike.evidence
    assert "smallest margin TOST shows at 3 seeds" in alike.evidence
    c = alike.tests[0].comparison
    cell = f"**not resolved** (MDE {c.mde(3):.1f}, margin ≥ {c.equivalence_margin(3):.1f} at 3 seeds)"
    assert c.equivalence_margin(3) > 3.0 and cell in claims_table([alike])
    fc = claims["an FC layer or an MLP after the concatenation does not help (it lowers AR@1)"]
    assert fc.verdict == HOLDS and fc.family == "Tab. VI, 12 epochs (2 claims)"
    text = claims_table(list(claims.values()))
    assert (
        text.count("\n|") == 3
        and "**not resolved** (MDE " in text
        and " at 3 seeds) | 2/3 |" in text
        and "**holds**" in text
    )
    assert "| **holds** | 3/3 | Tab. VI, 12 epochs (2 claims) |" in text  # the FC row only (no MLP run)


def test_a_tie_is_equivalent_within_its_margin_and_does_not_hold_beyond_it():
    seeds = range(1, 7)
    cat = [_run("cat", s, {"fused": 0.8}) for s in seeds]
    close = [_run("add", s, {"fused": 0.8 + (1 if s % 2 else -1) / QUERIES}, fusion="AddFusion") for s in seeds]
    far = [_run("add", s, {"fused": 0.6 + (1 if s % 2 else -1) / QUERIES}, fusion="AddFusion") for s in seeds]
    text = "concatenation and addition are alike: within ±3 AR@1"
    equivalent = _by_text(check_claims({"aggregation": cat + close}, []))[text]
    assert equivalent.verdict == EQUIVALENT and "| **equivalent** (within ±3) |" in claims_table([equivalent])
    assert _by_text(check_claims({"aggregation": cat + far}, []))[text].verdict == FAILS


def test_tables_pair_every_row_with_the_papers_choice():
    from minklocpp.reporting.report import table_loss_weights, table_modality, table_pooling

    runs = [_run("pp", s, {"fused": 0.9, "cloud": 0.6, "image": 0.5}) for s in SEEDS] + [
        _run("3d", s, {"cloud": 0.7}, modality="cloud") for s in SEEDS
    ]
    table = table_modality(runs, [_baseline("cloud", 0.3)])
    assert "| RGB + 3D | 90.0 ± 0.0 | 90.0 ± 0.0 [90.0, 90.0] | reference | 3 |" in table
    assert (
        "| 3D | 70.0 ± 0.0 | 70.0 ± 0.0 [70.0, 70.0] | RGB + 3D − this: +20.0 [" in table
        and ", 3/3 better | 3 |" in table
    )
    assert "| 3D, training-free (base_cloud) | 30.0 | 30.0 | learned − this: +40.0 [" in table
    pooling = table_pooling(
        [_run("gem", s, {"cloud": 0.8}, modality="cloud") for s in SEEDS]
        + [_run("mac", s, {"cloud": 0.3}, modality="cloud", pooling="MAC") for s in SEEDS]
    )
    assert "| 3D | -50.0 [" in pooling and ", 3/3 worse | reference |" in pooling
    lw = table_loss_weights(
        [_run("a0", s, {"fused": 0.5}, alpha=0.0, gaps=(0.1, 0.2)) for s in SEEDS]
        + [_run("a5", s, {"fused": 0.5}, alpha=0.5, gaps=(0.1, 0.2)) for s in SEEDS]
    )
    assert "| +0.0 [" in lw and "not resolved" in lw and "| reference |" in lw


def test_claims_report_groups_runs_by_dataset_and_table(tmp_path):
    import json

    from minklocpp.reporting.claims import claims_report

    base = _baseline("cloud", 0.2)
    base.path = tmp_path / "baseline"  # the newest baseline per name is chosen by its results.json's time
    base.path.mkdir()
    (base.path / "results.json").write_text(json.dumps(base.results))
    runs = [_run("pp", s, {"fused": 0.9}) for s in SEEDS] + [
        _run("3d", s, {"cloud": 0.5}, modality="cloud") for s in SEEDS
    ]
    for r in runs:
        r.config.ablation = {"table": "modality"}
    text = claims_report(runs + [base])
    assert text.startswith("### The paper's claims — synthetic")
    assert "| RGB + 3D beats 3D only | 96.7 vs 94.5 AR@1 (Tab. IV) | **holds** |" in text
    assert "beats the best training-free one (base_cloud)" in text
    assert claims_report(runs[:1] + [base]).count("\n| ") == 0  # one modality only: no claim to check
    assert "no ablation runs" in claims_report([base])


def test_optuna_table_reports_the_rank_correlation_of_objective_and_test():
    from minklocpp.reporting.report import table_optuna

    def trial(i: int, val: float, test: float) -> Run:
        cfg = OmegaConf.create({"loss": {"alpha": 0.1 * i, "beta": 0.0}})
        return Run(Path(f"t{i}"), cfg, {"val_ar1_best": val, "fused": {"ar1": test, "ar1p": test}})

    monotone = table_optuna([trial(i, 10.0 + i, 30.0 + 2 * i) for i in range(5)])
    # a perfect order of 5 trials: the exact permutation p is 2 / 5! (scipy's t approximation says ~1e-24)
    assert "Spearman ρ = 1.00 (permutation p = 0.017, 5 trials)" in monotone
    reversed_ = table_optuna([trial(i, 10.0 + i, 30.0 - i) for i in range(5)])
    assert "Spearman ρ = -1.00" in reversed_


def test_spearman_permutation_p_is_the_share_of_all_pairings_at_least_as_extreme():
    import itertools

    from minklocpp.reporting.report import spearman_permutation

    x, y = [3.0, 1.0, 4.0, 1.5, 5.0, 9.0], [2.0, 7.0, 1.0, 8.0, 2.5, 8.5]
    rho, p = spearman_permutation(x, y)
    assert rho == pytest.approx(stats.spearmanr(x, y).statistic)
    perms = [stats.spearmanr(x, perm).statistic for perm in itertools.permutations(y)]
    assert p == pytest.approx(sum(abs(r) >= abs(rho) - 1e-12 for r in perms) / len(perms))
    assert all(math.isnan(v) for v in spearman_permutation([1.0, 1.0, 1.0], [1.0, 2.0, 3.0]))


def test_the_papers_loss_weight_row_is_shared_with_the_modality_table_only_when_the_setup_matches():
    from minklocpp.reporting.report import shared_rows

    alpha0 = [_run("a0", s, {"fused": 0.5}, alpha=0.0, gaps=(-0.3, 0.2)) for s in SEEDS]
    fused = [_run("pp", s, {"fused": 0.8}) for s in SEEDS]
    other = [_run("pp_other", s, {"fused": 0.8}) for s in SEEDS]
    for r in other:
        r.config.trainer.max_epochs = 60  # another preset: never pooled
    tables = shared_rows({"loss_weights": alpha0, "modality": fused + other})
    assert [r.path.name for r in tables["loss_weights"][3:]] == ["pp_s1", "pp_s2", "pp_s3"]
    claim = next(c for c in check_claims({"loss_weights": alpha0, "modality": fused}, []) if "multi-head" in c.text)
    assert claim.verdict == HOLDS
    assert len(shared_rows({"loss_weights": alpha0 + fused, "modality": other})["loss_weights"]) == 6  # has its own row


def test_the_gem_pooling_row_is_shared_with_the_modality_tables_3d_runs():
    from minklocpp.reporting.report import shared_rows

    mac = [_run("mac", s, {"cloud": 0.4}, modality="cloud", pooling="MAC") for s in SEEDS]
    gem = [_run("3d", s, {"cloud": 0.7}, modality="cloud") for s in SEEDS]
    tables = shared_rows({"pooling": mac, "modality": gem})
    assert [r.path.name for r in tables["pooling"][3:]] == ["3d_s1", "3d_s2", "3d_s3"]
    assert check_claims({"pooling": mac, "modality": gem}, [])[-1].verdict == HOLDS
    for r in gem:
        r.config.data.loader.max_points = 4096  # another input: not the same model
    assert len(shared_rows({"pooling": mac, "modality": gem})["pooling"]) == 3


def test_the_plain_concatenation_row_is_shared_with_the_modality_tables_rgb_3d_runs():
    from minklocpp.reporting.report import shared_rows

    fc = [_run("fc", s, {"fused": 0.5}, head="FCHead") for s in SEEDS]
    add = [_run("add", s, {"fused": 0.7}, fusion="AddFusion") for s in SEEDS]
    concat = [_run("pp", s, {"fused": 0.8}) for s in SEEDS]
    unimodal = [_run("3d", s, {"cloud": 0.7}, modality="cloud") for s in SEEDS]
    tables = shared_rows({"aggregation": fc + add, "modality": concat + unimodal})
    assert [r.path.name for r in tables["aggregation"][6:]] == ["pp_s1", "pp_s2", "pp_s3"]
    claims = _by_text(check_claims({"aggregation": fc + add, "modality": concat + unimodal}, []))
    assert claims["an FC layer or an MLP after the concatenation does not help (it lowers AR@1)"].verdict == HOLDS
    for r in concat:
        r.config.loss.alpha = 0.0  # another loss: not the same model
    assert len(shared_rows({"aggregation": fc + add, "modality": concat})["aggregation"]) == 6


def test_a_setting_added_to_the_suite_after_a_run_does_not_keep_its_row_apart_but_another_test_set_does():
    from minklocpp.reporting.report import same_setup

    old, new = _run("old", 1, {"fused": 0.8}), _run("new", 2, {"fused": 0.8}, head="FCHead")
    new.config.data.loader.cache_mb = 512  # a key the older run's config lacks
    assert same_setup(old, new, ("model.fusion",))
    assert not same_setup(old, new)  # the fusion differs
    new.config.data.name = "synthetic_val3"  # another validation set
    assert not same_setup(old, new, ("model.fusion",))
    new.config.data.name = "synthetic"
    new.results["fused"]["num_queries"] = 2 * QUERIES + 1  # another test set under the same name
    assert not same_setup(old, new, ("model.fusion",))


def test_the_summary_puts_budgets_side_by_side_and_flags_a_verdict_that_depends_on_the_budget():
    from minklocpp.reporting.claims import PENDING, Claim, summary_table

    def claim(text: str, budget: str, verdict: str) -> Claim:
        return Claim(text, "paper", "beats", [], (), budget=budget, verdict=verdict)

    text = summary_table(
        [
            claim("a", "12 epochs", HOLDS),
            claim("a", "converged", FAILS),
            claim("b", "12 epochs", UNRESOLVED),
            claim("b", "converged", FAILS),
            claim("c", "12 epochs", HOLDS),
            claim("c", "converged", HOLDS),
            claim("d", "12 epochs", HOLDS),
            claim("d", "converged", PENDING),
            claim("e", "12 epochs", HOLDS),
        ]
    )
    assert "| claim | paper | 12 epochs | converged | depends on the budget |" in text
    assert "| a | paper | holds | does not hold | **yes** |" in text
    assert "| b | paper | not resolved | does not hold | resolved only at converged |" in text
    assert "| c | paper | holds | holds | no |" in text
    assert "| d | paper | holds | pending | — |" in text and "| e | paper | holds | — | — |" in text


def test_the_summary_says_pending_with_its_plans_progress():
    from minklocpp.reporting.claims import PENDING, Claim, summary_table

    pending = Claim(
        "a",
        "paper",
        "beats",
        [],
        (),
        budget="converged",
        verdict=PENDING,
        pending="pending: 3 of 15 planned runs done; step 2 waits for step 1",
    )
    text = summary_table([Claim("a", "paper", "beats", [], (), budget="12 epochs", verdict=HOLDS), pending])
    assert "| a | paper | holds | pending (3 of 15 planned runs done) | — |" in text
