"""The refined protocol on the generated towns (issue 31), shaped like PointNetVLAD's Table 3: one column per town
(the training town first), one row per evaluated model head and per training-free baseline (the floor), AR@1 and
AR@1% in each cell, and the generalisation gap (the training town's AR@1 minus the unseen towns' mean).

Its runs: ``eval.py`` runs of a checkpoint on a town (``data=synthetic_campus`` / ``_residential`` / ``_business``)
and that checkpoint's ``eval.py`` runs on other datasets (the training town), and the untuned training-free baselines
(``baseline.py tune=false``). :func:`split_towns` takes them out of the other tables (an untuned baseline is never
another table's floor, which are tuned on validation), :func:`towns_table` draws them.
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


def _dataset(run: Run) -> str:
    return str(run.results.get("dataset", ""))


def _is_eval(run: Run) -> bool:
    return run.config.get("task_name") == "eval" and not run.results.get("baseline") and bool(run.results.get("checkpoint"))


def _is_untuned_baseline(run: Run) -> bool:
    b = run.results.get("baseline")
    return bool(b) and b.get("tuned_on") is None and "conditions" not in run.results


def _checkpoint(run: Run) -> str:
    return str(run.results["checkpoint"])


def split_towns(runs: list[Run]) -> tuple[list[Run], list[Run]]:
    """(the towns table's runs, the others); without an evaluation on a town, every run is another table's."""
    evals = [r for r in runs if _is_eval(r)]
    on_towns = {_checkpoint(r) for r in evals if _dataset(r) in TOWNS}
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
    """Markdown: the table of the towns (module docstring) from the runs :func:`split_towns` gives it."""
    evals = [r for r in runs if _is_eval(r)]
    baselines = [r for r in runs if _is_untuned_baseline(r)]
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
    header = ["method", "trained on"] + [f"{label[d]} AR@1 / AR@1%" for d in columns] + ["gap AR@1 (trained − unseen)"]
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
    note = ("AR@1 / AR@1% (%) on each town's test set (its queries against every traversal's database), mean ± std "
            "over checkpoints of one name; the unseen towns are never trained on. Training-free rows: untuned "
            "(`tune=false`), the floor of each town. Gap: the training town's AR@1 minus the mean over the unseen towns.")
    return "\n".join(out) + "\n\n" + note


def towns_section(runs: list[Run]) -> str:
    """The report's section: title and table (empty without runs)."""
    if not runs:
        return ""
    return "### Generalisation to unseen towns (refined protocol, PointNetVLAD Tab. 3)\n\n" + towns_table(runs)
