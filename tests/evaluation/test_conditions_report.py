"""The Tab. VII table and the three claims' paired differences from hand-made conditions results (fast; the table
on a real tiny run is tests/evaluation/test_conditions_run.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from minklocpp.reporting.conditions import (
    DAY_CLAIM,
    NIGHT_CLAIM,
    RAIN_CLAIM,
    conditions_claims,
    conditions_table,
    tables_with_conditions,
)
from minklocpp.reporting.runs import find_runs
from minklocpp.reporting.statistics import one_sample_t, paired_t

CONDS = {
    "dawn": "day",
    "overcast": "day",
    "rain": "day",
    "day": "day",
    "night_headlights": "night",
    "night_rain": "night",
}
Q = 10  # queries per condition


def _result(
    primary: str, rates: dict[str, float], seed: int | None, rng: np.random.Generator, baseline: str | None = None
) -> dict:
    """A results.json with a conditions result: each condition's hits drawn at the given rate."""
    heads = {}
    for head in {"fused": ("fused", "cloud", "image")}.get(primary, (primary,)):
        heads[head] = {}
        for c in CONDS:
            hits = rng.random(Q) < rates[c]
            recall = hits | (rng.random(Q) < 0.3)
            heads[head][c] = {
                "success": 100 * hits.mean(),
                "recall_at_1": 100 * recall.mean(),
                "hits": "".join("1" if h else "0" for h in hits),
                "recall_hits": "".join("1" if h else "0" for h in recall),
            }
    conditions = {
        c: {
            "runs": [f"run_{c}"],
            "group": g,
            "num_queries": Q,
            "oracle": 100.0,
            "oracle_hits": "1" * Q,
            "places": list(range(Q)),
            "queries": [f"run_{c}/{i}" for i in range(Q)],
        }
        for c, g in CONDS.items()
    }
    doc = {
        "dataset": "synthetic_seasons",
        "primary": primary,
        primary: {"ar1": 50.0, "ar1p": 60.0},
        "conditions": {
            "reference": "ref",
            "database": 1500,
            "distance_m": 5.0,
            "angle_deg": 10.0,
            "recall_radius_m": 25.0,
            "place_m": 20.0,
            "poses": "true poses (pointcloud_poses_20m.csv)",
            "unlabelled": [],
            "conditions": conditions,
            "heads": heads,
            "model": {"seed": seed, "checkpoint": "x"},
        },
    }
    if baseline:
        doc["baseline"] = {"name": baseline, "params": {}}
    return doc


def _write(root, name: str, doc: dict) -> None:
    run = root / name
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(
        yaml.safe_dump({"paths": {"root_dir": ".", "output_dir": "x"}, "seed": 42})
    )
    (run / "results.json").write_text(json.dumps(doc))


RATES = {  # the paper's pattern: RGB + 3D best by day but rain, rain hurts 3D, RGB fails at night
    "RGB": {"dawn": 0.6, "overcast": 0.7, "rain": 0.8, "day": 0.6, "night_headlights": 0.1, "night_rain": 0.1},
    "3D": {"dawn": 0.7, "overcast": 0.7, "rain": 0.3, "day": 0.7, "night_headlights": 0.7, "night_rain": 0.5},
    "RGB + 3D": {"dawn": 0.9, "overcast": 0.9, "rain": 0.6, "day": 0.9, "night_headlights": 0.7, "night_rain": 0.5},
}
PRIMARY = {"RGB": "image", "3D": "cloud", "RGB + 3D": "fused"}


@pytest.fixture
def runs(tmp_path):
    rng = np.random.default_rng(0)
    for row, rates in RATES.items():
        for seed in (1, 2, 3):
            _write(tmp_path, f"{PRIMARY[row]}_s{seed}", _result(PRIMARY[row], rates, seed, rng))
    _write(tmp_path, "hog", _result("image", RATES["RGB"], None, rng, baseline="hog"))
    _write(tmp_path, "plain", {"dataset": "synthetic", "primary": "cloud", "cloud": {"ar1": 1.0, "ar1p": 2.0}})
    return find_runs([tmp_path])


def _rate(run, head: str, cond: str) -> float:
    bits = run.results["conditions"]["heads"][head][cond]["hits"]
    return 100.0 * bits.count("1") / len(bits)


def test_the_three_claims_give_per_seed_paired_differences(runs):
    claims = {c.text: c for c in conditions_claims(runs)}
    assert list(claims) == [DAY_CLAIM, RAIN_CLAIM, NIGHT_CLAIM]
    by = {
        (r.results["primary"], r.results["conditions"]["model"]["seed"]): r
        for r in runs
        if "conditions" in r.results and "baseline" not in r.results
    }
    day = ["dawn", "overcast", "day"]  # the day conditions but rain, in the table's order
    t_rgb, t_3d = claims[DAY_CLAIM].tests
    assert t_rgb.label == "RGB + 3D − RGB" and t_rgb.conditions == ("dawn", "overcast", "day")
    for s in (1, 2, 3):  # brute force: the mean over the conditions of the difference of hit rates
        expect = np.mean([_rate(by[("fused", s)], "fused", c) - _rate(by[("image", s)], "image", c) for c in day])
        assert t_rgb.per_seed[s] == pytest.approx(expect)
        expect = np.mean([_rate(by[("fused", s)], "fused", c) - _rate(by[("cloud", s)], "cloud", c) for c in day])
        assert t_3d.per_seed[s] == pytest.approx(expect)
    # the shape statistics.paired_t takes: its per-seed differences are these
    c = paired_t(t_rgb.a, t_rgb.b, places=t_rgb.places)
    assert c.n_seeds == 3 and np.allclose(c.per_seed, [t_rgb.per_seed[s] for s in (1, 2, 3)])
    (t_rain,) = claims[RAIN_CLAIM].tests
    for s in (1, 2, 3):
        expect = np.mean([_rate(by[("cloud", s)], "cloud", c) for c in day]) - _rate(by[("cloud", s)], "cloud", "rain")
        assert t_rain.per_seed[s] == pytest.approx(expect)
    assert t_rain.b is None and one_sample_t(t_rain.per_seed.values()).n_seeds == 3
    t_n3d, t_npp = claims[NIGHT_CLAIM].tests
    assert t_n3d.label == "3D − RGB" and t_n3d.conditions == ("night_headlights", "night_rain")
    assert paired_t(t_npp.a, t_npp.b, places=t_npp.places).diff == pytest.approx(np.mean(list(t_npp.per_seed.values())))
    # planned seeds only; a row missing is named
    assert set(conditions_claims(runs, seeds=[1, 2])[0].tests[0].per_seed) == {1, 2}
    rgb_less = [r for r in runs if r.results.get("primary") != "image" or "baseline" in r.results]
    partial = conditions_claims(rgb_less)
    assert partial[0].missing == ("no RGB runs",) and [t.label for t in partial[0].tests] == ["RGB + 3D − 3D"]
    assert partial[1].tests and not partial[1].missing and not partial[2].tests


def test_other_queries_cannot_be_paired(runs):
    bad = next(r for r in runs if r.results.get("primary") == "image" and "baseline" not in r.results)
    bad.results["conditions"]["conditions"]["dawn"]["queries"][0] = "elsewhere/1"
    with pytest.raises(ValueError, match="evaluated other queries"):
        conditions_claims(runs)


def test_table_rows_columns_and_the_papers_numbers(runs):
    table = conditions_table(runs)
    lines = table.splitlines()
    header = next(line for line in lines if line.startswith("| row"))
    assert header == (
        "| row | sensor | seeds | stands for | day: dawn | overcast summer (overcast) | rain | sun (day) | "
        "night: night (night_headlights) | night-rain (night_rain) |"
    )
    body = [line for line in lines if line.startswith("| ") and not line.startswith("| row")]
    rows = [line.split(" | ")[0].lstrip("| ") for line in body]
    # by sensor as in the paper: each sensor's learned row, its training-free rows, then the paper's rows
    assert rows == [
        "RGB",
        "training-free hog",
        "paper: DenseVLAD",
        "paper: NetVLAD",
        "3D",
        "paper: LPD-Net",
        "paper: MinkLoc3D",
        "RGB + 3D",
        "paper: MinkLoc++",
        "oracle (nearest in position)",
        "queries",
    ]
    fused = [r for r in runs if r.results.get("primary") == "fused"]
    cells = [_rate(r, "fused", "rain") for r in fused]
    recall = [r.results["conditions"]["heads"]["fused"]["rain"]["recall_at_1"] for r in fused]
    line = next(line for line in lines if line.startswith("| RGB + 3D |"))
    assert (
        f"{np.mean(cells):.1f} ± {np.std(cells, ddof=1):.1f} ({np.mean(recall):.1f} ± {np.std(recall, ddof=1):.1f})"
        in line
    )
    assert "| RGB + 3D | 3D+RGB | 1, 2, 3 | MinkLoc++ |" in line
    assert "| training-free hog | RGB | — | DenseVLAD / NetVLAD |" in table
    assert "| paper: MinkLoc3D | 3D | — | — | 89.2 | 90.3 | 66.3 | 87.4 | 86.1 | 58.0 |" in table
    assert "| queries | — | — | — | 10 | 10 | 10 | 10 | 10 | 10 |" in table


def test_report_hook_keeps_the_other_runs_apart(runs):
    seen = []

    def report(rs, plans):
        seen.extend(rs)
        return "OTHER TABLES\n"

    text = tables_with_conditions(runs, report)
    assert [r.path.name for r in seen] == ["plain"]
    assert text.startswith("OTHER TABLES\n")
    assert "Localisation per condition (paper Tab. VII) — synthetic_seasons" in text
    assert tables_with_conditions([r for r in runs if r.path.name == "plain"], report) == "OTHER TABLES\n"


def test_the_plan_beside_the_table_lists_progress_and_per_seed_differences(tmp_path):
    """A plan in the runs' folder: its progress, what is trained but not evaluated, the planned seeds' differences."""
    rng = np.random.default_rng(1)
    folder = tmp_path / "conditions"
    for row, rates in RATES.items():
        for seed in (1, 2, 3):
            _write(folder, f"{PRIMARY[row]}_s{seed}", _result(PRIMARY[row], rates, seed, rng))
    arms = [
        {"row": "RGB", "overrides": "x", "from": {"table": "m", "row": "RGB"}, "done": [1, 2, 3, 4]},
        {"row": "3D", "overrides": "x", "from": {"table": "m", "row": "3D"}, "done": [1, 2]},
        {"row": "RGB + 3D", "overrides": "x", "from": {"table": "m", "row": "RGB + 3D"}, "done": [1, 2, 3]},
    ]
    plan = {
        "table": "conditions",
        "dataset": "synthetic_seasons",
        "budget": "b",
        "preset": "p",
        "seeds": [1, 2, 3, 4],
        "arms": arms,
        "claims": [{"text": t} for t in (DAY_CLAIM, RAIN_CLAIM, NIGHT_CLAIM)],
    }
    (folder / "plan.yaml").write_text(yaml.safe_dump(plan, allow_unicode=True))
    runs = find_runs([folder])
    table = conditions_table(runs)
    # evaluated runs count (9 of 12), not the done lists (the trained runs)
    assert "Plan: `plan.yaml` of this folder, b, planned seeds 1, 2, 3, 4: 9 of 12 planned runs evaluated" in table
    assert "RGB: trained 1, 2, 3, 4, evaluated here 1, 2, 3; 3D: trained 1, 2, evaluated here 1, 2, 3" in table
    assert "Trained, not yet evaluated here: RGB seed 4." in table
    (day, _, _) = conditions_claims(runs, seeds=[1, 2, 3, 4])
    diffs = ", ".join(f"seed {s} {d:+.1f}" for s, d in sorted(day.tests[0].per_seed.items()))
    assert f"- {DAY_CLAIM} (paper: {day.paper}) — RGB + 3D − RGB: {diffs}; RGB + 3D − 3D:" in table
