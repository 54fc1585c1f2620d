"""The paper's procedure (Sec. III-B) on hand-made runs: step 1 names the dominating modality from the α = β = 0
runs' gaps, step 2 picks the other modality's weight by validation AR@1 (a tie to the smaller weight), step 3's plan
may hold only the chosen arm, and the procedure's claims wait for each step."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from omegaconf import OmegaConf

from minklocpp.reporting.claims import (
    DOMINATES,
    HOLDS,
    OVERFITS,
    PENDING,
    PROCEDURE_HELPS,
    PROCEDURE_VS_PAPER,
    UNRESOLVED,
    check_claims,
)
from minklocpp.reporting.plans import load_plan
from minklocpp.reporting.procedure import check_procedure_plan, grid, overfitting_gap, procedure_choice
from minklocpp.reporting.runs import Run
from test_claims import JITTER, _head

FIVE, THREE = (1, 2, 3, 4, 5), (1, 2, 3)


def _run(
    table: str,
    seed: int,
    alpha: float,
    beta: float,
    rate: float = 0.5,
    gap: float | None = None,
    val: float | None = None,
    dataset: str = "synthetic",
) -> Run:
    """``gap``: RGB's overfitting gap minus 3D's (fractions); ``val``: the best validation AR@1."""
    cfg = OmegaConf.create(
        {
            "seed": seed,
            "ablation": {"table": table},
            "modality": {"name": "multimodal"},
            "loss": {"alpha": alpha, "beta": beta},
            "trainer": {"max_epochs": 60},
            "data": {"name": dataset},
        }
    )
    results = {"dataset": dataset, "primary": "fused", "fused": _head(rate, seed)}
    if val is not None:
        results["val_ar1_best"] = val
    diag = None
    if gap is not None:
        diag = {"final": {"train": {"cloud": 0.6, "image": 0.5}, "val": {"cloud": 0.7, "image": 0.6 + gap}}}
    return Run(Path(f"runs/{table}_{alpha}_{beta}_s{seed}"), cfg, results, diag)


def _write(
    path: Path, table: str, dataset: str, seeds: tuple[int, ...], arms: list[dict], claims: list[str] = ()
) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    doc = {
        "table": table,
        "dataset": dataset,
        "budget": "b",
        "preset": "p",
        "epochs": None,
        "seeds": list(seeds),
        "arms": arms,
        "claims": [{"text": t} for t in claims],
    }
    (path / "plan.yaml").write_text(yaml.safe_dump(doc, allow_unicode=True))
    return path / "plan.yaml"


def _arm(a: float, b: float, done, **kw) -> dict:
    return {"row": f"α = {a:g}, β = {b:g}", "overrides": "x", "done": list(done), **kw}


def _plans(tmp_path: Path, lw_done=FIVE, sweep_done=THREE, chosen: tuple[float, float] | None = None) -> dict:
    lw = _write(
        tmp_path / "lw", "loss_weights_converged", "synthetic", FIVE, [_arm(0, 0, lw_done)], [DOMINATES, OVERFITS]
    )
    sweep = _write(
        tmp_path / "sw",
        "procedure_sweep",
        "synthetic_val3",
        THREE,
        [_arm(a, b, sweep_done) for a, b in sorted(set(grid("image") + grid("cloud")))],
    )
    arms = [
        _arm(0, 0, lw_done, **{"from": {"table": "loss_weights_converged", "row": "α = 0, β = 0"}}),
        _arm(0.5, 0, FIVE, **{"from": {"table": "modality_converged", "row": "RGB + 3D"}}),
    ]
    if chosen is not None:
        arms.append(_arm(*chosen, FIVE))
    conv = _write(
        tmp_path / "pc", "procedure_converged", "synthetic", FIVE, arms, [PROCEDURE_HELPS, PROCEDURE_VS_PAPER]
    )
    return {p.table: p for p in map(load_plan, (lw, sweep, conv))}


def _sweep(best: tuple[float, float], seeds=THREE) -> list[Run]:
    """Validation AR@1 40 everywhere, 50 at ``best`` (and 45 at beta = 0.8, the other grid)."""
    out = []
    for a, b in sorted(set(grid("image") + grid("cloud"))):
        for s in seeds:
            val = 50.0 if (a, b) == best else 45.0 if (a, b) == (0.0, 0.8) else 40.0
            out.append(_run("procedure_sweep", s, a, b, val=val + JITTER[s], dataset="synthetic_val3"))
    return out


def test_the_overfitting_gap_is_rgbs_minus_3ds_in_points():
    r = _run("t", 1, 0, 0, gap=0.3)  # RGB 0.5 -> 0.9 (+40), 3D 0.6 -> 0.7 (+10)
    assert overfitting_gap(r) == pytest.approx(30.0)
    assert overfitting_gap(_run("t", 1, 0, 0)) is None


@pytest.mark.parametrize(
    "gaps, dominating, tuned",
    [
        ((0.3, 0.2, 0.25, 0.1, -0.05), "image", [(w, 0.0) for w in (0.0, 0.2, 0.5, 0.8)]),  # RGB overfits more: tune α
        ((-0.3, -0.2, 0.05, -0.1, -0.05), "cloud", [(0.0, w) for w in (0.0, 0.2, 0.5, 0.8)]),  # 3D: tune β
    ],
)
def test_step_1_names_the_modality_with_the_larger_mean_gap_and_step_2_tunes_the_other(
    tmp_path, gaps, dominating, tuned
):
    plans = _plans(tmp_path)
    zero = [_run("loss_weights_converged", s, 0, 0, gap=g) for s, g in zip(FIVE, gaps)]
    best = tuned[2]
    choice = procedure_choice({"loss_weights_converged": zero, "procedure_sweep": _sweep(best)}, plans)
    assert choice.dominating == dominating and [r.weights for r in choice.rows] == tuned
    assert choice.weights == best and "is chosen" in choice.tuning
    assert choice.gaps[1] == pytest.approx(100 * gaps[0])


def test_each_step_waits_for_its_planned_runs(tmp_path):
    plans = _plans(tmp_path, lw_done=(1, 2, 3))
    zero = [_run("loss_weights_converged", s, 0, 0, gap=0.2) for s in (1, 2, 3)]
    choice = procedure_choice({"loss_weights_converged": zero}, plans)
    assert choice.dominating is None and "3 of 5 planned α = 0, β = 0 runs done" in choice.diagnosis
    plans = _plans(tmp_path, sweep_done=(1, 2))
    zero = [_run("loss_weights_converged", s, 0, 0, gap=0.2) for s in FIVE]
    choice = procedure_choice({"loss_weights_converged": zero, "procedure_sweep": _sweep((0.5, 0.0), (1, 2))}, plans)
    assert choice.dominating == "image" and choice.weights is None and "8 of 12 planned runs done" in choice.tuning


def test_a_tie_goes_to_the_smaller_weight(tmp_path):
    plans = _plans(tmp_path)
    zero = [_run("loss_weights_converged", s, 0, 0, gap=0.2) for s in FIVE]
    sweep = [r for r in _sweep((0.5, 0.0))]
    for r in sweep:
        if (r.config.loss.alpha, r.config.loss.beta) == (0.8, 0.0):
            r.results["val_ar1_best"] = next(
                x.results["val_ar1_best"] for x in sweep if (x.config.loss.alpha, x.seed) == (0.5, r.seed)
            )
    choice = procedure_choice({"loss_weights_converged": zero, "procedure_sweep": sweep}, plans)
    assert choice.weights == (0.5, 0.0)


def test_step_3s_plan_holds_only_the_chosen_arm(tmp_path):
    zero = [_run("loss_weights_converged", s, 0, 0, gap=-0.2) for s in FIVE]
    tables = {"loss_weights_converged": zero, "procedure_sweep": _sweep((0.0, 0.5))}
    choice = procedure_choice(tables, _plans(tmp_path))
    assert choice.weights == (0.0, 0.5)
    check_procedure_plan(_plans(tmp_path, chosen=(0.0, 0.5))["procedure_converged"], choice)
    with pytest.raises(ValueError, match=r"only the weights step 2 chose \(α = 0, β = 0.5\)"):
        check_procedure_plan(_plans(tmp_path, chosen=(0.0, 0.2))["procedure_converged"], choice)
    early = procedure_choice({"loss_weights_converged": zero[:3]}, _plans(tmp_path, lw_done=(1, 2, 3)))
    with pytest.raises(ValueError, match="added before step 2 of the procedure chose"):
        check_procedure_plan(_plans(tmp_path, chosen=(0.0, 0.5))["procedure_converged"], early)


def test_the_procedures_claims_wait_for_the_choice_then_compare_the_chosen_weights(tmp_path):
    zero = [_run("loss_weights_converged", s, 0, 0, rate=0.5, gap=-0.2) for s in FIVE]
    paper = [_run("modality_converged", s, 0.5, 0, rate=0.6 + JITTER.get(s, 0.0)) for s in FIVE]
    for r in paper:
        r.config.modality.name = "multimodal"
    sweep = _sweep((0.0, 0.5))
    base = {"loss_weights_converged": zero, "modality_converged": paper}
    # step 2 not run: both claims pending with the procedure's state
    claims = {
        c.text: c
        for c in check_claims(base, [], list(_plans(tmp_path, sweep_done=()).values()))
        if c.table == "procedure"
    }
    assert {c.verdict for c in claims.values()} == {PENDING}
    assert "step 2 (tune β, procedure_sweep): 0 of 12 planned runs done" in claims[PROCEDURE_HELPS].pending
    # chosen, but step 3's arm not trained (not yet in the plan)
    plans = _plans(tmp_path)
    choice = procedure_choice({**base, "procedure_sweep": sweep}, plans)
    claims = {c.text: c for c in check_claims(base, [], list(plans.values()), choice) if c.table == "procedure"}
    assert "step 3's arm α = 0, β = 0.5 has no runs yet" in claims[PROCEDURE_HELPS].pending
    # step 3 done: the chosen weights at 80 % beat both
    plans = _plans(tmp_path, chosen=(0.0, 0.5))
    chosen = [_run("procedure_converged", s, 0.0, 0.5, rate=0.8) for s in FIVE]
    claims = {
        c.text: c
        for c in check_claims({**base, "procedure_converged": chosen}, [], list(plans.values()), choice)
        if c.table == "procedure"
    }
    assert claims[PROCEDURE_HELPS].verdict == HOLDS and claims[PROCEDURE_VS_PAPER].verdict == HOLDS
    assert claims[PROCEDURE_HELPS].family == "Sec. III-B procedure, b (2 claims)"
    assert "3D dominates, so β is tuned" in claims[PROCEDURE_HELPS].evidence


def test_a_choice_of_the_papers_weights_compares_nothing_against_them(tmp_path):
    zero = [_run("loss_weights_converged", s, 0, 0, rate=0.5, gap=0.2) for s in FIVE]
    paper = [_run("modality_converged", s, 0.5, 0, rate=0.8) for s in FIVE]
    plans = _plans(tmp_path)
    choice = procedure_choice({"loss_weights_converged": zero, "procedure_sweep": _sweep((0.5, 0.0))}, plans)
    assert choice.weights == (0.5, 0.0) and "nothing more to train" in choice.training
    claims = {
        c.text: c
        for c in check_claims(
            {"loss_weights_converged": zero, "modality_converged": paper}, [], list(plans.values()), choice
        )
        if c.table == "procedure"
    }
    assert claims[PROCEDURE_HELPS].verdict == HOLDS
    assert claims[PROCEDURE_VS_PAPER].verdict == UNRESOLVED and "the same runs" in claims[PROCEDURE_VS_PAPER].evidence
