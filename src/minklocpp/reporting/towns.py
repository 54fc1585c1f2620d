"""The refined protocol on the generated towns (issue 31), shaped like PointNetVLAD's Table 3: one column per town
(the training town first), one row per evaluated model head and per training-free baseline (the floor), AR@1 and
AR@1% in each cell, and the generalisation gap (the training town's AR@1 minus the unseen towns' mean).

Its runs: ``eval.py`` runs of a checkpoint on a town (``data=synthetic_campus`` / ``_residential`` / ``_business``)
and that checkpoint's ``eval.py`` runs on other datasets (the training town), and the untuned training-free baselines
(``baseline.py tune=false``). :func:`split_towns` takes them out of the other tables (an untuned baseline is never
another table's floor, which are tuned on validation), :func:`towns_table` draws them.

Beside it, the other two protocols of docs/generalisation.md, from the same kind of runs: :func:`directions_table`
(``eval/directions=split`` on a set with reverse revisits, ``data=synthetic_reverse``: same-direction and reverse
recall per head and per baseline) and :func:`rotation_table` (``eval.corruptions=[yaw_...]``: AR@1 against the
query's yaw per head and per baseline, the clean result as 0 degrees).
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from minklocpp.heads import HEADS
from minklocpp.reporting.runs import Run
from minklocpp.run_dir import RunDir

TOWNS = {"synthetic_campus": "campus", "synthetic_residential": "residential", "synthetic_business": "business"}
"""The unseen towns: dataset name -> column label."""
TOWNS_HEADER = "| method | trained on |"
YAW = "yaw_rotation"
"""The description a yaw corruption's robustness rows start with (``corruptions.YawRotation``)."""
OCCLUSION = "occluding_block"
"""The occlusion beside the rotations in the rotation table (``corruptions.OccludingBlock``)."""


def _dataset(run: Run) -> str:
    return str(run.results.get("dataset", ""))


def _is_eval(run: Run) -> bool:
    return (
        run.config.get("task_name") == "eval"
        and not run.results.get("baseline")
        and bool(run.results.get("checkpoint"))
    )


def _is_untuned_baseline(run: Run) -> bool:
    b = run.results.get("baseline")
    return bool(b) and b.get("tuned_on") is None and "conditions" not in run.results


def _checkpoint(run: Run) -> str:
    return str(run.results["checkpoint"])


def _has_reverse(run: Run) -> bool:
    """An ``eval/directions=split`` result with at least one reverse revisit."""
    d = run.results.get("directions")
    return isinstance(d, dict) and bool((d.get("counts") or {}).get("reverse"))


def _yaw_rows(run: Run) -> list[dict]:
    """The run's robustness rows of a yaw rotation (``eval.corruptions=[yaw_...]``)."""
    rows = run.results.get("robustness") or []
    return [r for r in rows if str(r.get("description", "")).startswith(YAW)]


def _in_protocols(run: Run) -> bool:
    """Evaluated on an unseen town, on reverse revisits or with rotated queries."""
    return _dataset(run) in TOWNS or _has_reverse(run) or bool(_yaw_rows(run))


def split_towns(runs: list[Run]) -> tuple[list[Run], list[Run]]:
    """(the generalisation tables' runs, the others); without an evaluation on a town, on reverse revisits or with
    rotated queries, every run is another table's."""
    evals = [r for r in runs if _is_eval(r)]
    on_towns = {_checkpoint(r) for r in evals if _in_protocols(r)}
    if not on_towns:
        return [], runs
    mine = [r for r in runs if (_is_eval(r) and _checkpoint(r) in on_towns) or _is_untuned_baseline(r)]
    ids = {id(r) for r in mine}
    return mine, [r for r in runs if id(r) not in ids]


def _model_label(checkpoint: str) -> str:
    """The training run of a checkpoint: ``<run folder>`` of ``<run>/checkpoints/<file>.ckpt``."""
    p = Path(checkpoint)
    return p.parent.parent.name if p.parent.name == RunDir.CHECKPOINTS else p.parent.name


def _cell(results: list[dict]) -> str:
    ar1 = [r["ar1"] for r in results if r.get("ar1") is not None]
    ar1p = [r["ar1p"] for r in results if r.get("ar1p") is not None]
    if not ar1:
        return "—"
    sd = f" ± {np.std(ar1, ddof=1):.1f}" if len(ar1) > 1 else ""
    return f"{np.mean(ar1):.1f}{sd} / {np.mean(ar1p):.1f}"


def towns_table(runs: list[Run]) -> str:
    """Markdown: the table of the towns (module docstring) from the runs :func:`split_towns` gives it: the
    evaluations of checkpoints evaluated on a town and, as the floor, the baselines run on a town; an evaluation
    on reverse revisits is not a training town's."""
    runs = [r for r in runs if not _has_reverse(r)]
    town_ckpts = {_checkpoint(r) for r in runs if _is_eval(r) and _dataset(r) in TOWNS}
    evals = [r for r in runs if _is_eval(r) and _checkpoint(r) in town_ckpts]
    on_towns = {_baseline_name(r) for r in runs if _is_untuned_baseline(r) and _dataset(r) in TOWNS}
    baselines = [r for r in runs if _is_untuned_baseline(r) and _baseline_name(r) in on_towns]
    # the training town of a checkpoint: where else than on a town it was evaluated (eval.py of it on data=synthetic)
    homes_of: dict[str, set[str]] = defaultdict(set)
    for r in evals:
        if _dataset(r) not in TOWNS:
            homes_of[_checkpoint(r)].add(_dataset(r))
    trained_on = {c: ", ".join(sorted(h)) for c, h in homes_of.items()}
    home = sorted({_dataset(r) for r in evals + baselines} - set(TOWNS))
    columns = home + [t for t in TOWNS if any(_dataset(r) == t for r in evals + baselines)]
    label = {d: TOWNS.get(d, d) for d in columns}
    cells: dict[tuple[str, str], dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    homes: dict[tuple[str, str], str] = {}
    for r in evals:
        for head in HEADS:
            if isinstance(r.results.get(head), dict):
                key = (f"{_model_label(_checkpoint(r))} ({head})", "model")
                cells[key][_dataset(r)].append(r.results[head])
                homes[key] = trained_on.get(_checkpoint(r), "")
    latest: dict[tuple[str, str], Run] = {}
    for b in sorted(baselines, key=lambda b: str(b.path)):
        latest[(b.results["baseline"]["name"], _dataset(b))] = b
    for (name, dataset), b in sorted(latest.items()):
        head = b.results.get("primary")
        cells[(f"{name} ({head}), training-free", "floor")][dataset].append(b.results[head])
    header = ["method", "trained on", *(f"{label[d]} AR@1 / AR@1%" for d in columns), "gap AR@1 (trained − unseen)"]
    rows = []
    for (name, kind), per in sorted(cells.items(), key=lambda kv: (kv[0][1] != "model", kv[0][0])):
        home_ds = homes.get((name, kind))
        gap = "—"
        unseen = [np.mean([x["ar1"] for x in per[t]]) for t in TOWNS if per.get(t)]
        if home_ds and per.get(home_ds) and unseen:
            gap = f"{np.mean([x['ar1'] for x in per[home_ds]]) - np.mean(unseen):+.1f}"
        rows.append([name, home_ds or "—"] + [_cell(per.get(d, [])) for d in columns] + [gap])
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    note = (
        "AR@1 / AR@1% (%) on each town's test set (its queries against every traversal's database), mean ± std "
        "over checkpoints of one name; the unseen towns are never trained on. Training-free rows: untuned "
        "(`tune=false`), the floor of each town. Gap: the training town's AR@1 minus the mean over the unseen towns."
    )
    return "\n".join(out) + "\n\n" + note


def _baseline_name(run: Run) -> str:
    return str(run.results["baseline"]["name"])


def _ar(r: dict | None, key: str = "ar1") -> float | None:
    return None if not isinstance(r, dict) else r.get(key)


def _mean_cell(values: list[tuple[float | None, float | None]], fmt: str = "{:.1f}") -> str:
    """``a / b`` of the means over the runs (± the std of ``a`` over more than one), — without values."""
    a = [x for x, _ in values if x is not None]
    b = [y for _, y in values if y is not None]
    if not a:
        return "—"
    sd = f" ± {np.std(a, ddof=1):.1f}" if len(a) > 1 else ""
    return fmt.format(np.mean(a)) + sd + (" / " + fmt.format(np.mean(b)) if b else "")


def _rows_by_method(runs: list[Run]) -> list[tuple[str, list[tuple[Run, str]]]]:
    """(row label, [(run, head)]): one row per checkpoint name and head, then one per baseline (the latest run of
    each name and dataset), labelled as in the towns table."""
    models: dict[str, list[tuple[Run, str]]] = defaultdict(list)
    floors: dict[str, dict[str, tuple[Run, str]]] = defaultdict(dict)
    for r in sorted(runs, key=lambda r: str(r.path)):
        if _is_eval(r):
            for head in HEADS:
                if isinstance(r.results.get(head), dict):
                    models[f"{_model_label(_checkpoint(r))} ({head})"].append((r, head))
        elif _is_untuned_baseline(r):
            head = str(r.results.get("primary"))
            floors[f"{_baseline_name(r)} ({head}), training-free"][_dataset(r)] = (r, head)
    return sorted(models.items()) + [(k, list(v.values())) for k, v in sorted(floors.items())]


def directions_table(runs: list[Run]) -> str:
    """Markdown: per head and per baseline, R@1 / AR@1 of the same-direction and of the reverse revisits (queries
    whose heading differs from their nearest true neighbour's by more than ``reverse_deg``) on each evaluated set
    with reverse revisits, and the reverse − same gap of AR@1; empty without such a run."""
    runs = [r for r in runs if _has_reverse(r)]
    if not runs:
        return ""
    sets = sorted({_dataset(r) for r in runs})
    header = [
        "method",
        "test set",
        "same-direction R@1 / AR@1",
        "reverse R@1 / AR@1",
        "reverse − same AR@1",
        "evaluations same / reverse",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    deg = sorted({float(r.results["directions"]["reverse_deg"]) for r in runs})
    for label, members in _rows_by_method(runs):
        for dataset in sets:
            per = [(r, h) for r, h in members if _dataset(r) == dataset]
            splits = [r.results["directions"]["heads"].get(h) for r, h in per]
            splits = [s for s in splits if s]
            if not splits:
                continue
            same = [(s["same"]["recall_at_1"], s["same"]["ar1"]) for s in splits]
            rev = [(s["reverse"]["recall_at_1"], s["reverse"]["ar1"]) for s in splits]
            gaps = [b[1] - a[1] for a, b in zip(same, rev) if a[1] is not None and b[1] is not None]
            counts = {f"{s['same']['num_queries']} / {s['reverse']['num_queries']}" for s in splits}
            lines.append(
                f"| {label} | {dataset} | {_mean_cell(same)} | {_mean_cell(rev)} | "
                + (f"{np.mean(gaps):+.1f}" if gaps else "—")
                + f" | {', '.join(sorted(counts))} |"
            )
    note = (
        f"R@1 pooled over the split's (query, database run) evaluations, AR@1 the mean over run pairs holding one "
        "(%); a revisit is reverse when the query's heading differs from its nearest true neighbour's by more "
        f"than {'/'.join(f'{d:g}' for d in deg)}° (`eval/directions=split`). "
        "Mean ± std over checkpoints of one name; "
        "training-free rows untuned, the floor."
    )
    return "\n".join(lines) + "\n\n" + note


def _column(row: dict) -> tuple[float, str] | None:
    """(sort key, column label) of a robustness row of the rotation table: a yaw by its angle in degrees, the
    random yaw after them, the occlusion last; None for another corruption."""
    desc = str(row.get("description", ""))
    if desc.startswith(OCCLUSION):
        return 500.0, "occluding block"
    if not desc.startswith(YAW):
        return None
    if "angle_deg=None" in desc:
        return 400.0, "random yaw"
    angle = float(desc.split("angle_deg=")[1].rstrip(")"))
    return angle, f"yaw {angle:g}°"


def rotation_table(runs: list[Run]) -> str:
    """Markdown: per head and per baseline, AR@1 / AR@1% with the queries turned about their vertical axis (each
    angle of the runs' yaw corruptions; 0°: the clean result), and with an occluding block where the runs have it,
    on each evaluated set; empty without a run with a yaw corruption."""
    runs = [r for r in runs if _yaw_rows(r)]
    if not runs:
        return ""
    rows_of = {id(r): [(c, row) for row in r.results["robustness"] if (c := _column(row))] for r in runs}
    columns = sorted({c for r in runs for c, _ in rows_of[id(r)]})
    sets = sorted({_dataset(r) for r in runs})
    header = ["method", "test set", "0° (clean)"] + [label for _, label in columns]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for label, members in _rows_by_method(runs):
        for dataset in sets:
            per = [(r, h) for r, h in members if _dataset(r) == dataset]
            if not per:
                continue
            cells = [_mean_cell([(_ar(r.results[h]), _ar(r.results[h], "ar1p")) for r, h in per])]
            for key in columns:
                got = [row.get(h) for r, h in per for c, row in rows_of[id(r)] if c == key]
                used = {g.get("used") for g in got if isinstance(g, dict)} - {None}
                tag = f" [{', '.join(sorted(used))}]" if used and used != {h for _, h in per} else ""
                cells.append(_mean_cell([(_ar(g), _ar(g, "ar1p")) for g in got]) + tag)
            lines.append(f"| {label} | {dataset} | " + " | ".join(cells) + " |")
    note = (
        "AR@1 / AR@1% (%) with every query cloud turned about its vertical axis against the clean database "
        "(`eval.corruptions=[yaw_30,yaw_90,yaw_180,yaw_random]`; random: a seeded yaw per query, the same draw for "
        "models and baselines of one `data.loader.seed`); the image is not turned. Occluding block: the points "
        "of a random square of a fifth of the cloud's extent removed. Mean ± std over checkpoints of one name; "
        "training-free rows untuned (Scan Context is rotation-invariant by design)."
    )
    return "\n".join(lines) + "\n\n" + note


def towns_section(runs: list[Run]) -> str:
    """The report's section: title and tables (empty without runs)."""
    if not runs:
        return ""
    parts = []
    if any(_is_eval(r) and _dataset(r) in TOWNS for r in runs):
        title = "### Generalisation to unseen towns (refined protocol, PointNetVLAD Tab. 3)"
        parts.append(title + "\n\n" + towns_table(runs))
    if table := directions_table(runs):
        parts.append("### Reverse revisits (same-direction vs reverse, KITTI 08)\n\n" + table)
    if table := rotation_table(runs):
        parts.append("### Rotated queries (AR@1 against the query's yaw)\n\n" + table)
    return "\n\n".join(parts)
