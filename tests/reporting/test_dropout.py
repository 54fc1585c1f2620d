"""The modality-dropout table and claims on hand-made runs: rows told by the config, the no-dropout rows taken
from the other plans' arms (from:), verdicts with known answers."""

from __future__ import annotations

from pathlib import Path

import yaml
from omegaconf import OmegaConf

from minklocpp.reporting.claims import (
    BOTH_VS_MULTI_HEAD,
    DROPOUT_HELPS,
    DROPOUT_VS_MULTI_HEAD,
    FAILS,
    HOLDS,
    PENDING,
    UNRESOLVED,
    check_claims,
    claims_report,
)
from minklocpp.reporting.plans import load_plan
from minklocpp.reporting.report import report, table_dropout, with_sources
from minklocpp.reporting.rows import row_of
from minklocpp.reporting.runs import Run
from test_claims import JITTER, _head

SEEDS = (1, 2, 3)
DROPOUT = {
    "_target_": "minklocpp.models.modality_dropout.ModalityDropout",
    "rate": 0.667,
    "modalities": ["cloud", "image"],
}


def _run(name: str, seed: int, rate: float, alpha: float, dropout: bool, table: str) -> Run:
    model = {"modality_dropout": DROPOUT if dropout else None}
    cfg = OmegaConf.create(
        {
            "seed": seed,
            "ablation": {"table": table},
            "modality": {"name": "multimodal"},
            "loss": {"alpha": alpha, "beta": 0.0},
            "model": model,
            "trainer": {"max_epochs": 60},
            "data": {"name": "synthetic", "loader": {"max_points": 1024}},
        }
    )
    results = {
        "dataset": "synthetic",
        "primary": "fused",
        "fused": _head(rate, seed),
        "cloud": _head(0.5, seed),
        "image": _head(0.4, seed),
    }
    return Run(Path(f"runs/{name}_s{seed}"), cfg, results)


def _plan(tmp_path: Path, done: list[int] | None = None) -> Path:
    """A dropout plan with the two no-dropout rows from the other tables, like docs/results/dropout_converged."""
    done = list(SEEDS) if done is None else done
    plan = {
        "table": "dropout_converged",
        "dataset": "synthetic",
        "budget": "converged",
        "preset": "converged",
        "epochs": None,
        "seeds": list(SEEDS),
        "arms": [
            {
                "row": "no dropout, α = 0, β = 0",
                "overrides": "x",
                "from": {"table": "loss_weights_converged", "row": "α = 0, β = 0"},
                "done": done,
            },
            {
                "row": "no dropout, α = 0.5, β = 0",
                "overrides": "x",
                "from": {"table": "modality_converged", "row": "RGB + 3D"},
                "done": done,
            },
            {"row": "modality dropout 0.667 (cloud or image), α = 0, β = 0", "overrides": "x", "done": done},
            {"row": "modality dropout 0.667 (cloud or image), α = 0.5, β = 0", "overrides": "x", "done": done},
        ],
        "claims": [{"text": t} for t in (DROPOUT_HELPS, DROPOUT_VS_MULTI_HEAD, BOTH_VS_MULTI_HEAD)],
    }
    path = tmp_path / "dropout_converged" / "plan.yaml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(plan, allow_unicode=True))
    return path


def _tables(drop0: float, drop5: float) -> dict[str, list[Run]]:
    """alpha = beta = 0 at 50 % hits, the multi-head loss at 90 %; dropout rows at the given rates (+- a query)."""
    return {
        "loss_weights_converged": [_run("a0", s, 0.5, 0.0, False, "loss_weights_converged") for s in SEEDS],
        "modality_converged": [_run("pp", s, 0.9, 0.5, False, "modality_converged") for s in SEEDS],
        "dropout_converged": (
            [_run("d0", s, drop0 + JITTER[s], 0.0, True, "dropout_converged") for s in SEEDS]
            + [_run("d5", s, drop5 + JITTER[s], 0.5, True, "dropout_converged") for s in SEEDS]
        ),
    }


def test_rows_name_the_remedy_and_the_loss_weights():
    assert (
        row_of("dropout_converged", _run("d", 1, 0.5, 0.0, True, "t"))
        == "modality dropout 0.667 (cloud or image), α = 0, β = 0"
    )
    assert row_of("dropout_converged", _run("d", 1, 0.5, 0.5, False, "t")) == "no dropout, α = 0.5, β = 0"
    old = _run("d", 1, 0.5, 0.5, False, "t")
    del old.config.model["modality_dropout"]  # a run from before the option existed
    assert row_of("dropout_converged", old) == "no dropout, α = 0.5, β = 0"


def test_the_no_dropout_rows_come_from_the_other_plans_arms(tmp_path):
    plan = load_plan(_plan(tmp_path))
    tables = _tables(0.6, 0.8)
    got = with_sources(tables, [plan])["dropout_converged"]
    assert sorted(r.path.name for r in got) == sorted([f"{n}_s{s}" for n in ("d0", "d5", "a0", "pp") for s in SEEDS])
    assert with_sources(with_sources(tables, [plan]), [plan])["dropout_converged"] == got  # each run once
    planned, exploratory = plan.split(got)
    assert len(planned) == 12 and not exploratory


def test_dropout_claims_have_known_verdicts(tmp_path):
    plan = load_plan(_plan(tmp_path))
    # dropout with alpha = beta = 0 at 70 %: beats the fused loss alone (50), loses to the multi-head loss (90);
    # both together at 90 +- a query: no difference from the multi-head loss
    claims = {c.text: c for c in check_claims(_tables(0.7, 0.9), [], [plan])}
    assert claims[DROPOUT_HELPS].verdict == HOLDS
    assert claims[DROPOUT_VS_MULTI_HEAD].verdict == FAILS
    assert claims[BOTH_VS_MULTI_HEAD].verdict == UNRESOLVED and "MDE at 3 seeds" in claims[BOTH_VS_MULTI_HEAD].evidence
    assert claims[DROPOUT_HELPS].family == "modality dropout, converged (3 claims)"
    assert "dropout, α = β = 0 − α = β = 0 +20.6 [" in claims[DROPOUT_HELPS].evidence  # 70 % + the jitter's 0.6


def test_an_unfinished_dropout_plan_is_pending_with_its_progress(tmp_path):
    plan = load_plan(_plan(tmp_path, done=[1, 2]))
    tables = {k: [r for r in v if r.seed in (1, 2)] for k, v in _tables(0.7, 0.9).items()}
    claims = [c for c in check_claims(tables, [], [plan]) if c.table == "dropout"]
    assert len(claims) == 3 and {c.verdict for c in claims} == {PENDING}
    assert all(c.pending == "pending: 8 of 12 planned runs done" for c in claims)
    runs = [r for rs in tables.values() for r in rs]
    text = claims_report(runs, [plan])
    assert (
        f"| {DROPOUT_HELPS} | — (not in the paper; MinkLoc++v2 uses dropout at rate 0.667) | — "
        "| pending (8 of 12 planned runs done) | — |" in text
    )


def test_the_dropout_table_pairs_every_row_with_the_multi_head_loss(tmp_path):
    runs = [r for rs in _tables(0.7, 0.9).values() for r in rs]
    text = table_dropout(runs)
    rows = {line.split(" | ")[0].lstrip("| "): line for line in text.splitlines() if line.startswith("| ")}
    assert "| reference |" in rows["no dropout, α = 0.5, β = 0"]
    assert "| -40.0 [" in rows["no dropout, α = 0, β = 0"] and "worse" in rows["no dropout, α = 0, β = 0"]
    assert "| -19.4 [" in rows["modality dropout 0.667 (cloud or image), α = 0, β = 0"]
    plan = _plan(tmp_path)
    for r in runs:  # the runs in the plan's folders: report() finds the plan beside them
        r.path = plan.parent.parent / r.config.ablation.table / r.path.name
    section = report(runs, [load_plan(plan)]).split(
        "### Modality dropout and the multi-head loss, converged — synthetic, ", 1
    )[1]
    assert section.startswith("converged, 12 planned runs\n")
