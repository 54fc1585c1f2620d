"""The evaluation protocols ``eval.py`` runs beside the PointNetVLAD one on ``eval_set``.

* ``eval.sets``: more evaluation sets of the dataset, each scored like ``eval_set`` (the refined
  protocol: ``data=refined_pickles eval.sets=[oxford,business,residential,university]``);
* ``eval.loop_closure``: revisit detection along each trajectory of the evaluated set
  (:mod:`minklocpp.evaluation.loop_closure`; ``data=kitti``, or ``data=custom eval_set=trajectory``);
* ``eval.directions`` (``eval/directions=split``): the evaluated set's same-direction and reverse revisits scored
  apart (:mod:`minklocpp.evaluation.directions`).

Each adds a key to ``results.json`` (``sets``, ``loop_closure``, ``directions``; schemas in docs/run_directory.md).
"""

from __future__ import annotations

from typing import Any

import hydra
import numpy as np
from omegaconf import DictConfig

from minklocpp.evaluation.directions import DirectionSplit, directions_text
from minklocpp.evaluation.loop_closure import StemTimes, evaluate_loop_closure
from minklocpp.tasks.conditions import run_conditions
from minklocpp.tasks.instantiate import build_option
from minklocpp.tasks.verify import loop_closure_verifier


def _names(cfg: DictConfig) -> list[str]:
    sets = cfg.get("eval", {}).get("sets") or []
    if isinstance(sets, str):
        raise ValueError(f"eval.sets must be a list of evaluation-set names, e.g. [oxford,business], got {sets!r}")
    return [str(s) for s in sets]


def check_protocols(cfg: DictConfig, available: list[str]) -> None:
    """Before any set is embedded: the named sets exist and the loop-closure parameters make sense."""
    unknown = [s for s in _names(cfg) if s not in available]
    if unknown:
        raise ValueError(
            f"eval.sets: {unknown} are not evaluation sets of data={cfg.data.name}; it has {sorted(available)}"
        )
    lc = cfg.get("eval", {}).get("loop_closure")
    if lc and lc.get("enabled"):
        if not float(lc.revisit_radius) > 0 or float(lc.exclusion_s) < 0:
            raise ValueError(
                f"eval.loop_closure: revisit_radius must be > 0 and exclusion_s >= 0, got {lc.revisit_radius}, "
                f"{lc.exclusion_s}"
            )
    build_directions(cfg)


def build_directions(cfg: DictConfig) -> DirectionSplit | None:
    """The split ``eval.directions`` configures (``eval/directions=split``), or None (ValueError naming the key)."""
    return build_option(cfg, "eval.directions", DirectionSplit)


def run_directions(cfg: DictConfig, layout: Any, descriptors: dict, rankers: dict | None = None) -> dict | None:
    """``eval.directions`` on the evaluated set's descriptors (None when it is not configured; ``rankers``: heads
    ranked by their own distance, the training-free baselines); prints its table."""
    split = build_directions(cfg)
    if split is None:
        return None
    result = split(layout, descriptors, rankers)
    print("\n" + directions_text(result))
    return result


def run_sets(cfg: DictConfig, module: Any, datamodule: Any, trainer: Any) -> dict[str, dict]:
    """Score every set of ``eval.sets`` (results.json and descriptors.npz stay those of ``eval_set``)."""
    out: dict[str, dict] = {}
    names = _names(cfg)
    if not names:
        return out
    main_set, main_dir = datamodule.test_set, module.output_dir
    main = (module.last_results, module.last_descriptors, module.last_layout)
    try:
        module.output_dir = None
        for name in names:
            datamodule.test_set = name
            trainer.test(module, datamodule=datamodule, verbose=False)
            out[name] = {k: v.to_dict() for k, v in module.last_results.items()}
    finally:
        datamodule.test_set, module.output_dir = main_set, main_dir
        module.last_results, module.last_descriptors, module.last_layout = main
    return out


def run_loop_closure(cfg: DictConfig, module: Any, cloud_root: str | None = None) -> dict | None:
    """``eval.loop_closure`` on the descriptors of the evaluated set, per trajectory and descriptor; with
    ``eval.verify`` set and the set's clouds under ``cloud_root``, also verified (the key ``verified``)."""
    lc = cfg.get("eval", {}).get("loop_closure")
    if not lc or not lc.get("enabled"):
        return None
    layout = module.last_layout
    times_of = hydra.utils.instantiate(lc.times) if lc.get("times") is not None else StemTimes()
    times = np.asarray(times_of(layout.rel_path), dtype=np.float64)
    false_radius = None if lc.get("false_radius") is None else float(lc.false_radius)
    res = evaluate_loop_closure(
        module.last_descriptors,
        layout.rel_path,
        layout.position,
        times,
        float(lc.revisit_radius),
        float(lc.exclusion_s),
        false_radius,
        **loop_closure_verifier(cfg, layout, cloud_root),
    )
    return {"revisit_radius": float(lc.revisit_radius), "exclusion_s": float(lc.exclusion_s), "trajectories": res}


def sets_table(sets: dict[str, dict]) -> str:
    names = [n for n in ("fused", "cloud", "image") if any(n in r for r in sets.values())]
    lines = [f"{'set':<14}" + "".join(f"{n + ' AR@1 / AR@1%':>26}" for n in names)]
    for s, r in sets.items():
        lines.append(
            f"{s:<14}"
            + "".join(f"{r[n]['ar1']:>12.2f} / {r[n]['ar1p']:6.2f}      " if n in r else f"{'—':>26}" for n in names)
        )
    return "\n".join(lines)


def loop_closure_table(doc: dict) -> str:
    lines = [
        f"loop closure (revisit <= {doc['revisit_radius']} m, frames >= {doc['exclusion_s']} s apart)",
        f"{'trajectory':<14}{'descriptor':<12}{'F1max':>7}{'R@1':>8}{'revisits':>10}{'queries':>9}"
        f"{'verified F1max':>16}{'R@1':>8}{'k':>4}{'ms/query':>10}",
    ]
    for run, per in doc["trajectories"].items():
        for name, r in per.items():
            r1 = f"{r['recall_at_1']:.2f}" if r["recall_at_1"] is not None else "—"
            v = r.get("verified")
            ver = ""
            if v is not None:  # eval.verify: the same detector with its top-k verified
                vr1 = f"{v['recall_at_1']:.2f}" if v["recall_at_1"] is not None else "—"
                ver = f"{v['f1_max']:>16.3f}{vr1:>8}{v['k']:>4}{v['ms_per_query']:>10.0f}"
            lines.append(
                f"{run:<14}{name:<12}{r['f1_max']:>7.3f}{r1:>8}{r['num_revisits']:>10}{r['num_queries']:>9}{ver}"
            )
    return "\n".join(lines)


def run_protocols(cfg: DictConfig, module: Any, datamodule: Any, trainer: Any) -> dict:
    """The protocols as configured; returns the keys to add to results.json and prints their tables."""
    extra: dict = {}
    # on eval_set's descriptors, before other sets replace them
    lc = run_loop_closure(cfg, module, getattr(getattr(datamodule, "files", None), "cloud_root", None))
    conditions = run_conditions(cfg, module.last_layout, module.last_descriptors, checkpoint=module.checkpoint_path)
    if conditions is not None:  # eval.protocol (minklocpp.tasks.conditions)
        extra["conditions"] = conditions
    directions = run_directions(cfg, module.last_layout, module.last_descriptors)
    if directions is not None:
        extra["directions"] = directions
    sets = run_sets(cfg, module, datamodule, trainer)
    if sets:
        extra["sets"] = sets
        print("\nEvaluation sets (eval.sets):")
        print(sets_table(sets))
    if lc is not None:
        extra["loop_closure"] = lc
        print()
        print(loop_closure_table(lc))
    return extra
