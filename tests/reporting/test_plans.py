"""Plans before the runs: a planned table's verdicts use exactly its planned runs; the others are exploratory;
an unfinished plan gives pending verdicts; bad plan files are refused naming the file and key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from minklocpp.reporting.claims import HOLDS, PENDING, check_claims, claims_report
from minklocpp.reporting.plans import find_plans, load_plan
from minklocpp.reporting.report import report

from test_claims import JITTER, _run

ROOT = Path(__file__).resolve().parents[2]


def _plan(tmp_path: Path, table: str = "modality", seeds=(1, 2, 3), done=None, **extra) -> Path:
    done = list(seeds) if done is None else done
    data = {
        "table": table,
        "dataset": "synthetic",
        "budget": "12 epochs (preset=cpu)",
        "preset": "cpu",
        "epochs": 12,
        "seeds": list(seeds),
        "arms": [
            {"row": "RGB + 3D", "overrides": "experiment=minklocpp", "done": done},
            {"row": "3D", "overrides": "experiment=minkloc3d_gem", "done": done},
        ],
        "claims": [{"text": "RGB + 3D beats 3D only"}],
    }
    data.update(extra)
    folder = tmp_path / table
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "plan.yaml").write_text(yaml.safe_dump(data, allow_unicode=True))
    return folder / "plan.yaml"


def _runs(seeds, fused_lead: float = 0.3) -> list:
    """RGB + 3D ahead of 3D by ``fused_lead`` in seeds 1-3, behind by as much in seeds 4 and later."""
    out = []
    for s in seeds:
        lead = fused_lead if s <= 3 else -fused_lead
        out.append(_run("pp", s, {"fused": 0.5 + lead + JITTER.get(s, 0.0)}))
        out.append(_run("3d", s, {"cloud": 0.5}, modality="cloud"))
    return out


def test_the_verdict_uses_the_planned_seeds_and_the_others_are_exploratory(tmp_path):
    plan = load_plan(_plan(tmp_path))
    runs = _runs((1, 2, 3, 4, 5))  # seeds 4-5 point the other way: they must not change the verdict
    claim = check_claims({"modality": runs}, [], [plan])[0]
    assert claim.verdict == HOLDS and claim.budget == "12 epochs (preset=cpu)"
    assert "exploratory, not in the verdict: 3D seeds 4, 5, RGB + 3D seeds 4, 5" in claim.evidence
    assert check_claims({"modality": runs}, [])[0].verdict != HOLDS  # without the plan all 5 seeds count


def test_an_unfinished_plan_gives_pending_verdicts_with_its_progress(tmp_path):
    plan = load_plan(_plan(tmp_path, seeds=(1, 2, 3, 4, 5), done=[1, 2, 3]))
    claim = check_claims({"modality": _runs((1, 2, 3))}, [], [plan])[0]
    assert claim.verdict == PENDING and "pending: 6 of 10 planned runs done; interim numbers" in claim.evidence
    empty = load_plan(_plan(tmp_path / "later", seeds=(1, 2), done=[]))
    claims = check_claims({}, [], [empty])
    assert [(c.text, c.verdict) for c in claims] == [("RGB + 3D beats 3D only", PENDING)]


def test_done_lists_must_match_the_runs(tmp_path):
    plan = load_plan(_plan(tmp_path, done=[1, 2]))
    with pytest.raises(
        ValueError,
        match=r"plan.yaml: arm 'RGB \+ 3D' lists done seeds \[1, 2\], but the runs hold planned seeds \[1, 2, 3\]",
    ):
        check_claims({"modality": _runs((1, 2, 3))}, [], [plan])


def test_a_planned_run_of_another_budget_is_refused(tmp_path):
    plan = load_plan(_plan(tmp_path))
    runs = _runs((1, 2, 3))
    runs[0].config.trainer.max_epochs = 60
    with pytest.raises(ValueError, match="trained 60 epochs, the plan's budget is 12"):
        plan.split(runs)


def test_a_claim_the_plan_does_not_name_is_refused(tmp_path):
    plan = load_plan(_plan(tmp_path, claims=[{"text": "RGB + 3D beats RGB only"}]))
    with pytest.raises(
        ValueError, match="the claim 'RGB \\+ 3D beats 3D only' of table 'modality' is not among the plan's claims"
    ):
        check_claims({"modality": _runs((1, 2, 3))}, [], [plan])


@pytest.mark.parametrize(
    "edit, message",
    [
        ({"seeds": "1-3"}, "'seeds' must be a list of integer seeds"),
        ({"seeds": [1, 1]}, "lists a seed twice"),
        ({"epochs": 0}, "'epochs' must be a positive integer or null"),
        ({"arms": []}, "'arms' must be a non-empty list"),
        ({"arms": [{"row": "3D"}]}, r"arms\[0\] needs 'row'"),
        (
            {"arms": [{"row": "3D", "overrides": "x", "done": [4]}]},
            r"arms\[0\].done lists seeds \[4\] that are not planned",
        ),
        ({"claims": [{"text": "x", "margin": -1}]}, r"claims\[0\].margin must be a positive number"),
        ({"budget": ""}, "'budget' must be a non-empty string"),
    ],
)
def test_bad_plan_files_are_refused_naming_the_file_and_key(tmp_path, edit, message):
    path = _plan(tmp_path, **edit)
    with pytest.raises(ValueError, match=message) as e:
        load_plan(path)
    assert str(path) in str(e.value)


def test_a_missing_key_and_bad_yaml_are_refused(tmp_path):
    path = tmp_path / "plan.yaml"
    path.write_text("table: modality\n")
    with pytest.raises(ValueError, match="plan.yaml: no 'dataset'"):
        load_plan(path)
    path.write_text("table: [\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_plan(path)


def test_plans_are_found_beside_the_runs_folders_and_shown_in_the_tables(tmp_path):
    _plan(tmp_path)
    _plan(tmp_path, table="modality_converged", done=[], budget="converged (preset=converged)", epochs=None)
    runs = _runs((1, 2, 3, 4))
    for r in runs:
        r.path = tmp_path / "modality" / r.path.name
        r.config.ablation = {"table": "modality"}
    plans = find_plans(runs)
    assert sorted(p.table for p in plans) == ["modality", "modality_converged"]
    text = report(runs, plans)
    assert "— synthetic, 12 epochs (preset=cpu), 6 planned runs (+2 exploratory)" in text
    assert "Exploratory runs, beyond the plan" in text and "| RGB + 3D | 4 |" in text
    assert "converged (preset=converged): planned, 0 of 6 planned runs done" in text
    claims = claims_report(runs, plans)
    assert (
        "| RGB + 3D beats 3D only | 96.7 vs 94.5 AR@1 (Tab. IV) | holds | pending (0 of 6 planned runs done) | — |"
        in claims
    )


def test_the_committed_plans_load_and_name_the_converged_tables():
    plans = {p.table: p for p in map(load_plan, sorted((ROOT / "docs" / "results").glob("*/plan.yaml")))}
    assert {
        "modality",
        "loss_weights",
        "pooling",
        "aggregation",
        "recipes",
        "recipes_converged",
        "modality_converged",
        "loss_weights_converged",
    } <= set(plans)
    for name in ("modality_converged", "loss_weights_converged"):
        p = plans[name]
        assert (
            p.preset == "converged_round2"
            and len(p.seeds) >= 5
            and all("preset=converged_round2" in a.overrides for a in p.arms)
        )
    descriptive = [a.row for a in plans["loss_weights_converged"].arms if a.descriptive]
    assert descriptive == ["α = 0.2, β = 0", "α = 0.8, β = 0"]
    assert all(len(a.seeds) == 3 for a in plans["loss_weights_converged"].arms if a.descriptive)
