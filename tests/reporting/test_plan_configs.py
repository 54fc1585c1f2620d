"""A plan's arms still compose the config their committed runs were trained with.

The presets are live (``preset=converged`` is the CPU default trained longer, whatever the default is today);
the values a plan was carried out with are pinned in the plan's own overrides, its sweep file, or a frozen
preset (``preset=converged_round2``). This test composes every arm of every plan under docs/results/ as the
plan writes it, beside one archived run of the arm, and compares every key the run recorded: a preset edited
under a plan in flight, or a frozen preset edited at all, fails here, naming the plan, the arm and the keys.
"""

from __future__ import annotations

import shlex
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from minklocpp.reporting.plans import load_plan
from minklocpp.reporting.rows import row_of
from minklocpp.reporting.runs import find_runs
from minklocpp.tasks.resume import flatten, is_location
from tinydata import REPO

PLANS = sorted((REPO / "docs" / "results").glob("*/plan.yaml"))
# keys that say where or how a run computes, not what: its folders, Hydra's own, the seed and the table label
# (set by the plan per run), and the sparse backend (every backend computes the same convolution; a checkpoint
# of one loads under any other, tests/sparse)
NOT_COMPARED = ("paths.", "hydra.", "seed", "threads", "ablation.", "model.cloud.backbone.backend.")


def _arm_runs() -> list[tuple[Path, str, Path, str]]:
    """(plan file, row, archived run, the arm's overrides) for one archived run of each arm with a done seed."""
    out = []
    for path in PLANS:
        plan = load_plan(path)
        runs = find_runs([path.parent])
        for arm in plan.arms:
            if arm.source is not None or not arm.done or "(" in arm.overrides:  # prose, not a command line
                continue
            mine = sorted(
                (r for r in runs if row_of(plan.table, r) == arm.row and r.seed in arm.done), key=lambda r: r.path.name
            )
            if mine:
                out.append((path, arm.row, mine[0].path, arm.overrides))
    return out


def _sweep_values(argv: list[str]) -> list[str]:
    """For an arm run by a sweep file (``+sweep=<name>``, with ``--config-dir sweeps``): the search path, and the
    sweep's single-valued parameters the arm does not set (Hydra's sweeper adds them to every job)."""
    names = [a.split("=", 1)[1] for a in argv if a.startswith("+sweep=")]
    if not names:
        return []
    params = OmegaConf.load(REPO / "sweeps" / "sweep" / f"{names[0]}.yaml").hydra.sweeper.params
    given = {a.split("=", 1)[0].lstrip("+") for a in argv}
    extra = [f"{k}={v}" for k, v in params.items() if k not in given and "," not in str(v)]
    return [f"hydra.searchpath=[file://{REPO / 'sweeps'}]", *extra]


def test_every_arm_composes_its_runs_config():
    cases = _arm_runs()
    assert len(cases) >= 20  # the committed plans' arms with runs (a folder layout change must not empty this)
    problems = []
    with initialize_config_dir(str(REPO / "conf"), version_base=None):
        for path, row, run, overrides in cases:
            plan = load_plan(path)
            saved = flatten(OmegaConf.load(run / ".hydra" / "config.yaml"))
            argv = shlex.split(overrides) + [f"seed={saved['seed']}"]
            argv += _sweep_values(argv)
            now = flatten(compose("train", overrides=argv))
            skip = NOT_COMPARED + (("trainer.max_epochs",) if plan.plateau else ())  # the plateau rule extends it
            if now.get("model.cloud") is None:  # RGB only: optimizer.lr governs no parameter (test_learning_rates)
                skip += ("optimizer.lr",)
            # keys moved or turned into interpolations since (the config's layout, not its values) are not compared
            differ = {
                k: (saved[k], now[k])
                for k in saved.keys() & now.keys()
                if not k.startswith(skip)
                and not is_location(k)
                and saved[k] != now[k]
                and not any(isinstance(v, str) and v.startswith("${") for v in (saved[k], now[k]))
            }
            if differ:
                problems.append(f"{path.parent.name}/plan.yaml, arm '{row}' ({run.name}): {differ}")
    assert not problems, "arms that no longer compose their runs' config:\n" + "\n".join(problems)


@pytest.mark.parametrize("frozen, live", [("converged_round2", "converged"), ("sweep_round2", "sweep")])
def test_a_frozen_preset_is_its_live_preset_plus_the_pinned_values(frozen, live):
    """The frozen presets differ from the live ones in the pinned inputs and loss weights only."""
    with initialize_config_dir(str(REPO / "conf"), version_base=None):
        a = flatten(compose("train", overrides=[f"preset={frozen}"]))
        b = flatten(compose("train", overrides=[f"preset={live}"]))
    assert {k for k in a.keys() | b.keys() if a.get(k) != b.get(k)} == {
        "loss.alpha",
        "loss.beta",
        "data.loader.max_points",
    }
    assert (a["loss.alpha"], a["loss.beta"], a["data.loader.max_points"]) == (0.333, 0.333, 1024)
