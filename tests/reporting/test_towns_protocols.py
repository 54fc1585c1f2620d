"""The reverse-revisit and rotation tables beside the towns table (reporting/towns.py), from hand-made run
summaries: which runs they take, their rows and cells, and that the towns table is left as it was."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from minklocpp.reporting.report import report
from minklocpp.reporting.runs import Run
from minklocpp.reporting.towns import directions_table, rotation_table, split_towns, towns_table

CKPT = "logs/plans/modality_converged/3d_s1/checkpoints/epoch045.ckpt"
FUSED_CKPT = "logs/plans/modality_converged/rgb_3d_s1/checkpoints/epoch050.ckpt"


def _split(same: tuple[float, float], reverse: tuple[float | None, float | None], n: tuple[int, int]) -> dict:
    return {
        "same": {"recall_at_1": same[0], "ar1": same[1], "num_queries": n[0], "num_pairs": 4},
        "reverse": {"recall_at_1": reverse[0], "ar1": reverse[1], "num_queries": n[1], "num_pairs": 4 if n[1] else 0},
    }


def _directions(heads: dict, reverse: int) -> dict:
    return {"reverse_deg": 90.0, "poses": "generated", "counts": {"same": 300, "reverse": reverse}, "heads": heads}


def _yaw(angle: float | None, **heads: dict) -> dict:
    return {"corruption": "yaw", "description": f"yaw_rotation (angle_deg={angle})", **heads}


def _run(name: str, task: str, results: dict) -> Run:
    cfg = {"task_name": task} if task == "baseline" else {"task_name": task, "ckpt_path": results["checkpoint"]}
    return Run(Path(f"/runs/{name}"), OmegaConf.create(cfg), results)


def _eval(name: str, dataset: str, ckpt: str, heads: dict, **extra) -> Run:
    return _run(name, "eval", {"dataset": dataset, "checkpoint": ckpt, "primary": next(iter(heads)), **heads, **extra})


def _baseline(name: str, which: str, dataset: str, ar1: float, **extra) -> Run:
    res = {
        "dataset": dataset,
        "eval_set": "test",
        "checkpoint": None,
        "primary": "cloud",
        "baseline": {"name": which, "params": {}, "tuned_on": None, "tuning": []},
        "cloud": {"ar1": ar1, "ar1p": ar1 + 5, "num_queries": 10},
        **extra,
    }
    return _run(name, "baseline", res)


def _cloud(ar1: float, ar1p: float, used: str = "cloud") -> dict:
    return {"ar1": ar1, "ar1p": ar1p, "used": used}


def reverse_runs() -> list[Run]:
    return [
        _eval(
            "rev_3d",
            "synthetic_reverse",
            CKPT,
            {"cloud": _cloud(50.0, 60.0)},
            directions=_directions({"cloud": _split((80.0, 81.0), (10.0, 12.0), (320, 300))}, 300),
        ),
        _eval(
            "rev_fused",
            "synthetic_reverse",
            FUSED_CKPT,
            {"fused": _cloud(55.0, 65.0), "image": _cloud(40.0, 50.0)},
            directions=_directions(
                {
                    "fused": _split((90.0, 90.5), (20.0, 21.0), (320, 300)),
                    "image": _split((70.0, 70.0), (0.0, 0.0), (320, 300)),
                },
                300,
            ),
        ),
        _baseline(
            "rev_sc",
            "scan_context",
            "synthetic_reverse",
            20.0,
            directions=_directions({"cloud": _split((25.0, 26.0), (15.0, 16.5), (320, 300))}, 300),
        ),
    ]


def test_reverse_revisits_each_head_and_baseline_same_beside_reverse():
    table = directions_table(reverse_runs())
    lines = table.splitlines()
    assert lines[0] == (
        "| method | test set | same-direction R@1 / AR@1 | reverse R@1 / AR@1 | reverse − same AR@1 "
        "| evaluations same / reverse |"
    )
    assert lines[2:6] == [
        "| 3d_s1 (cloud) | synthetic_reverse | 80.0 / 81.0 | 10.0 / 12.0 | -69.0 | 320 / 300 |",
        "| rgb_3d_s1 (fused) | synthetic_reverse | 90.0 / 90.5 | 20.0 / 21.0 | -69.5 | 320 / 300 |",
        "| rgb_3d_s1 (image) | synthetic_reverse | 70.0 / 70.0 | 0.0 / 0.0 | -70.0 | 320 / 300 |",
        "| scan_context (cloud), training-free | synthetic_reverse | 25.0 / 26.0 | 15.0 / 16.5 | -9.5 | 320 / 300 |",
    ]
    assert "more than 90°" in table
    # a set without reverse revisits (the standard town) is no row of it
    plain = _eval(
        "std",
        "synthetic",
        CKPT,
        {"cloud": _cloud(70.0, 80.0)},
        directions=_directions({"cloud": _split((70.0, 70.0), (None, None), (808, 0))}, 0),
    )
    assert directions_table([plain]) == ""


def rotation_runs() -> list[Run]:
    yaw = [
        _yaw(30.0, cloud=_cloud(30.0, 50.0)),
        _yaw(None, cloud=_cloud(20.0, 30.0)),
        _yaw(180.0, cloud=_cloud(35.0, 45.0)),
    ]
    return [
        _eval(
            "std_3d",
            "synthetic",
            CKPT,
            {"cloud": _cloud(70.0, 80.0)},
            robustness=yaw
            + [
                {
                    "corruption": "occluding_block",
                    "description": "occluding_block (area=0.2)",
                    "cloud": _cloud(60.0, 70.0),
                }
            ],
        ),
        _eval(
            "std_fused",
            "synthetic",
            FUSED_CKPT,
            {"fused": _cloud(75.0, 85.0)},
            robustness=[_yaw(30.0, fused=_cloud(40.0, 55.0, used="cloud"))],
        ),
        _baseline(
            "rot_sc",
            "scan_context",
            "synthetic",
            9.0,
            robustness=[
                _yaw(30.0, cloud=_cloud(9.0, 13.0)),
                _yaw(180.0, cloud=_cloud(9.5, 13.5)),
                _yaw(None, cloud=_cloud(8.0, 12.0)),
            ],
        ),
    ]


def test_rotation_table_is_ar1_against_the_yaw_clean_first_random_then_occlusion_last():
    lines = rotation_table(rotation_runs()).splitlines()
    assert lines[0] == "| method | test set | 0° (clean) | yaw 30° | yaw 180° | random yaw | occluding block |"
    assert lines[2:5] == [
        "| 3d_s1 (cloud) | synthetic | 70.0 / 80.0 | 30.0 / 50.0 | 35.0 / 45.0 | 20.0 / 30.0 | 60.0 / 70.0 |",
        # the fused head answered with the cloud
        "| rgb_3d_s1 (fused) | synthetic | 75.0 / 85.0 | 40.0 / 55.0 [cloud] | — | — | — |",
        "| scan_context (cloud), training-free | synthetic | 9.0 / 14.0 | 9.0 / 13.0 | 9.5 / 13.5 | 8.0 / 12.0 | — |",
    ]
    assert rotation_table([_eval("plain", "synthetic", CKPT, {"cloud": _cloud(70.0, 80.0)})]) == ""
    occluded = [
        {"corruption": "occluding_block", "description": "occluding_block (area=0.2)", "cloud": _cloud(6.0, 7.0)}
    ]
    only_occluded = _eval("occl", "synthetic", CKPT, {"cloud": _cloud(70.0, 80.0)}, robustness=occluded)
    assert rotation_table([only_occluded]) == ""


def test_the_protocols_runs_leave_the_other_tables_and_the_towns_table_as_they_were():
    town = [
        _eval("std_town", "synthetic", CKPT, {"cloud": _cloud(70.0, 80.0)}),
        _eval("campus", "synthetic_campus", CKPT, {"cloud": _cloud(60.0, 70.0)}),
        _baseline("sc_campus", "scan_context", "synthetic_campus", 13.0),
        _baseline("sc_std", "scan_context", "synthetic", 9.0),
    ]
    before = towns_table(town)
    other = _eval("other", "synthetic", "other/checkpoints/x.ckpt", {"cloud": _cloud(50.0, 60.0)})
    hog = _baseline("hog_rot", "hog", "synthetic", 30.0, robustness=[_yaw(30.0, cloud=_cloud(30.0, 35.0))])
    runs = town + reverse_runs() + rotation_runs() + [other, hog]
    mine, others = split_towns(runs)
    assert [r.path.name for r in others] == ["other"]
    # no reverse-revisit column, no row of a baseline never run on a town, no model never evaluated on one
    assert towns_table(mine) == before.replace(
        "| 3d_s1 (cloud) | synthetic | 70.0 / 80.0 |", "| 3d_s1 (cloud) | synthetic | 70.0 ± 0.0 / 80.0 |"
    )
    # a checkpoint evaluated only on reverse revisits is taken out of the other tables too
    assert split_towns(reverse_runs()[1:])[1] == []
    text = report(mine, [])
    order = [text.index(t) for t in ("### Generalisation to unseen towns", "### Reverse revisits", "### Rotated")]
    assert order == sorted(order)
