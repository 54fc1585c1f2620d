"""The conditions protocol (``eval/protocol=conditions``) in ``eval.py`` and ``baseline.py``: built from the
config and checked against the evaluation set before anything is embedded, then run on the descriptors of the
evaluated set; its result goes to ``results.json`` under ``conditions``.

    python src/eval.py ckpt_path=<run> data=synthetic_seasons eval/protocol=conditions
    python src/baseline.py baseline=hog data=synthetic_seasons eval/protocol=conditions tune=false
    python src/eval.py ckpt_path=<run> data=oxford_pickles data.root=... eval/protocol=conditions \\
        eval/protocol/labels=runs eval/protocol/poses=trajectory 'eval.protocol.labels.runs={<run>: night, ...}' \\
        eval.protocol.labels.reference=<run>
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from minklocpp.evaluation.conditions import ConditionsProtocol
from minklocpp.evaluation.protocol import Ranker
from minklocpp.run_dir import RunDir
from minklocpp.tasks.instantiate import build_option


def build_protocol(cfg: DictConfig) -> ConditionsProtocol | None:
    """The protocol ``eval.protocol`` configures, or None when it is null (ValueError naming the key)."""
    return build_option(cfg, "eval.protocol", ConditionsProtocol, (ValueError, TypeError, OSError))


def check_conditions(cfg: DictConfig, datamodule: Any, set_name: str | None = None) -> ConditionsProtocol | None:
    """Before the model runs: build the protocol, prepare the data if needed and split the evaluated set
    (``set_name``, default the data module's test set) by condition, so a wrong run name or a missing poses
    file stops the command at once."""
    protocol = build_protocol(cfg)
    if protocol is None:
        return None
    datamodule.prepare_data()
    datamodule.setup("test")
    layout = datamodule.layouts[set_name or datamodule.test_set]
    split = protocol.split(layout)
    protocol.poses.poses(layout)
    if not split.queries:
        raise ValueError("eval.protocol.labels: no run but the reference has a condition; nothing to evaluate")
    return protocol


def model_of(checkpoint: str | None) -> dict[str, Any]:
    """The evaluated model: its checkpoint and, from the training run's saved config, its seed, dataset,
    modality and ablation table (None where the run directory is not found)."""
    info: dict[str, Any] = {"checkpoint": checkpoint, "seed": None, "trained_on": None, "modality": None, "table": None}
    if not checkpoint:
        return info
    path = Path(checkpoint)
    for folder in (path.parent, path.parent.parent, path):
        cfg_path = folder / RunDir.CONFIG
        if cfg_path.is_file():
            cfg = OmegaConf.load(cfg_path)
            info.update(
                seed=OmegaConf.select(cfg, "seed", default=None),
                trained_on=OmegaConf.select(cfg, "data.name", default=None),
                modality=OmegaConf.select(cfg, "modality.name", default=None),
                table=OmegaConf.select(cfg, "ablation.table", default=None),
                run=str(folder),
            )
            break
    return info


def run_conditions(
    cfg: DictConfig,
    layout: Any,
    descriptors: dict,
    rankers: dict[str, Ranker] | None = None,
    checkpoint: str | None = None,
) -> dict | None:
    """The protocol on the evaluated set's descriptors (None when ``eval.protocol`` is null); prints its table."""
    protocol = build_protocol(cfg)
    if protocol is None:
        return None
    result = protocol(layout, descriptors, rankers)
    result["model"] = model_of(checkpoint)
    print("\n" + conditions_text(result))
    return result


def conditions_text(result: dict) -> str:
    """Text table: per condition, queries, the oracle and each descriptor's success (R@1 at the recall radius)."""
    conds = list(result["conditions"])
    heads = list(result["heads"])
    lines = [
        f"conditions protocol: database {result['reference']} ({result['database']} entries); localised = top-1 within "
        f"{result['distance_m']:g} m and {result['angle_deg']:g} deg ({result['poses']}); "
        f"R@1 = top-1 within {result['recall_radius_m']:g} m",
        f"{'condition':<18}{'group':<7}{'queries':>8}{'oracle':>8}" + "".join(f"{h + ' loc (R@1)':>22}" for h in heads),
    ]
    for c in conds:
        info = result["conditions"][c]
        cells = []
        for h in heads:
            r = result["heads"][h][c]
            cells.append(f"{'—':>22}" if r["success"] is None else f"{r['success']:>13.1f} ({r['recall_at_1']:5.1f})")
        oracle = "—" if info["oracle"] is None else f"{info['oracle']:.1f}"
        lines.append(f"{c:<18}{info['group']:<7}{info['num_queries']:>8}{oracle:>8}" + "".join(cells))
    return "\n".join(lines)
