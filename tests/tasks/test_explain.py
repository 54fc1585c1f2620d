"""`explain` attributes each value of a composed config to the files and overrides that set it, checked against a
brute-force oracle that uses nothing but ``hydra.compose``: give every claimed setting a distinct sentinel, then
take them away from the last one back: each time the composed value must be the sentinel of the setting the
explanation puts last, and once all are gone the key must be absent (no unclaimed file sets it)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from minklocpp.tasks.explain import COMMAND_LINE, Explanation, explain, format_explanations, leaves, main

REPO = Path(__file__).resolve().parents[2]
CONF = REPO / "conf"
ABSENT = "<absent>"


def composed_value(conf: Path, name: str, overrides: list[str], key: str):
    """The oracle's view: the unresolved value of ``key`` in ``hydra.compose``'s config, or ABSENT."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        node = OmegaConf.to_container(compose(config_name=name, overrides=overrides), resolve=False)
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return ABSENT
        node = node[part]
    return node


def _rewrite(file: Path, written: str, value=ABSENT) -> None:
    """Set the key ``written`` (dotted, as the file writes it) of a YAML config file to ``value``, or delete it;
    the ``# @package`` header is kept."""
    header = [line for line in file.read_text().splitlines() if line.startswith("# @package")]
    data = OmegaConf.to_container(OmegaConf.load(file), resolve=False)
    *path, last = written.split(".")
    node = data
    for part in path:
        node = node[part]
    assert last in node, f"{file} does not write {written}"
    if value is ABSENT:
        del node[last]
    else:
        node[last] = value
    file.write_text("\n".join(header + [OmegaConf.to_yaml(OmegaConf.create(data))]))


def _override(overrides: list[str], line: str, value=ABSENT) -> list[str]:
    """``overrides`` with ``line`` replaced by the same key set to ``value``, or dropped."""
    out = []
    for o in overrides:
        if o != line:
            out.append(o)
        elif value is not ABSENT:
            out.append(f"{o.split('=', 1)[0]}={value}")
    return out


def check_against_oracle(conf: Path, name: str, overrides: list[str], explanation: Explanation) -> None:
    """``conf`` is a scratch copy: its files are rewritten."""
    key, settings = explanation.key, explanation.settings
    assert settings, f"{key}: no setting claimed"
    assert composed_value(conf, name, overrides, key) == explanation.value
    sentinels = [f"sentinel{i}" for i in range(len(settings))]
    for s, sentinel in zip(settings, sentinels):
        if s.source == COMMAND_LINE:
            overrides = _override(overrides, s.written, sentinel)
        else:
            _rewrite(Path(s.source), s.written, sentinel)
    for i in reversed(range(len(settings))):
        assert composed_value(conf, name, overrides, key) == sentinels[i], (key, settings[i])
        s = settings[i]
        if s.source == COMMAND_LINE:
            overrides = _override(overrides, f"{s.written.split('=', 1)[0]}={sentinels[i]}")
        else:
            _rewrite(Path(s.source), s.written)
    assert composed_value(conf, name, overrides, key) == ABSENT, f"{key}: a setting the explanation missed"


def _files(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return root


TINY = {
    # _self_ after a group: the primary's grp.x beats grp/a's; the preset (global) comes after both
    "main.yaml": "defaults:\n  - grp: a\n  - _self_\n  - preset: p1\n  - optional exp: null\ngrp:\n  x: 1\ntop: 0\n",
    "other.yaml": "defaults:\n  - _self_\n  - grp@alt: a\nalt:\n  x: 100\ntop: 1\n",
    "grp/a.yaml": "x: 2\ny: 3\nz:\n  deep: 1\n",
    "grp/b.yaml": "x: 20\n",
    "preset/base.yaml": "# @package _global_\ngrp:\n  x: 4\n  y: 5\ntop: 4\n",
    # p1 extends base (base first, then p1's own); p2 writes its own before base's and switches grp to b
    "preset/p1.yaml": "# @package _global_\ndefaults:\n  - base\n  - _self_\ngrp:\n  x: 6\n",
    "preset/p2.yaml": "# @package _global_\ndefaults:\n  - _self_\n  - base\n  - override /grp: b\n"
    "grp:\n  y: 60\ntop: 6\n",
    "exp/e.yaml": "# @package _global_\ndefaults:\n  - override /preset: p2\ngrp:\n  z:\n    deep: 9\n",
}


@pytest.mark.parametrize(
    "name, overrides, key, sources, final",
    [
        ("main", [], "grp.x", ["grp/a", "main", "preset/base", "preset/p1"], 6),
        ("main", [], "grp.y", ["grp/a", "preset/base"], 5),
        ("main", ["preset=p2"], "grp.x", ["grp/b", "main", "preset/base"], 4),
        ("main", ["preset=p2"], "top", ["main", "preset/p2", "preset/base"], 4),
        ("main", ["exp=e"], "grp.z.deep", ["exp/e"], 9),  # e switches the preset to p2, p2 grp to b
        ("main", ["exp=e", "grp=a", "grp.x=7"], "grp.x", ["grp/a", "main", "preset/base", COMMAND_LINE], 7),
        ("other", [], "alt.x", ["other", "grp/a"], 2),
    ],
)
def test_a_tiny_tree_against_the_oracle(tmp_path, name, overrides, key, sources, final):
    conf = _files(tmp_path / "conf", TINY)
    (e,) = explain([key], name, overrides, conf)
    assert e.value == final
    got = [
        s.source if s.source == COMMAND_LINE else str(Path(s.source).relative_to(conf).with_suffix(""))
        for s in e.settings
    ]
    assert got == sources
    check_against_oracle(conf, name, overrides, e)


def test_a_prefix_explains_every_key_under_it(tmp_path):
    conf = _files(tmp_path / "conf", TINY)
    found = explain(["grp"], "main", ["exp=e"], conf)
    assert [e.key for e in found] == ["grp.x", "grp.y", "grp.z.deep"]
    for e in found:
        check_against_oracle(
            _files(tmp_path / e.key, TINY), "main", ["exp=e"], explain([e.key], "main", ["exp=e"], tmp_path / e.key)[0]
        )


@pytest.mark.parametrize(
    "name, overrides, key",
    [
        ("train", [], "loss.alpha"),
        ("train", ["experiment=minklocpp", "preset=converged_round2"], "loss.alpha"),
        ("train", ["experiment=minklocpp", "preset=converged_round2", "loss.alpha=0.7"], "loss.alpha"),
        ("train", ["preset=converged_round2"], "data.loader.max_points"),
        ("eval", [], "data.loader.test_set"),
    ],
)
def test_the_real_tree_against_the_oracle(tmp_path, name, overrides, key):
    conf = shutil.copytree(CONF, tmp_path / "conf")
    (e,) = explain([key], name, overrides, conf)
    check_against_oracle(conf, name, overrides, e)


def test_loss_alpha_under_the_converged_preset_reads_in_composition_order():
    found = explain(["loss.alpha"], "train", ["experiment=minklocpp", "preset=converged_round2", "loss.alpha=0.7"])
    assert format_explanations(found).splitlines() == [
        "loss.alpha = 0.7",
        "  conf/loss/multi_head.yaml          alpha: 0.5",
        "  conf/preset/cpu.yaml               loss.alpha: 0.5",
        "  conf/preset/converged_round2.yaml  loss.alpha: 0.333",
        "  conf/experiment/minklocpp.yaml     loss.alpha: 0.5",
        "  command line                       loss.alpha=0.7    <- final",
    ]


def test_every_key_of_the_train_config_ends_with_its_composed_value():
    overrides = ["experiment=minklocpp", "preset=converged"]
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = OmegaConf.to_container(compose(config_name="train", overrides=overrides), resolve=False)
    keys = leaves(cfg)
    found = {e.key: e for e in explain([""], "train", overrides) if not e.key.startswith("hydra.")}
    assert sorted(found) == sorted(keys)
    for key, e in found.items():
        assert e.settings and e.settings[-1].value == e.value, key


def test_the_command_lines():
    run = [sys.executable, "src/train.py", "--explain", "loss.alpha", "preset=sweep_round2"]
    proc = subprocess.run(run, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines()[0] == "loss.alpha = 0.333"
    assert proc.stdout.splitlines()[-1].endswith("loss.alpha: 0.333    <- final")
    proc = subprocess.run(
        [sys.executable, "src/explain.py", "-cn", "eval", "loss.alfa"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip() == "explain.py: error: eval.yaml composed with [] has no key 'loss.alfa'"


def test_a_bad_choice_or_a_sweep_is_refused_with_one_line(capsys):
    assert main(["loss.alpha", "preset=nonesuch"]) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after the warnings of Hydra's plugin scan
    assert err.startswith("explain.py: error: ") and "preset" in err and "nonesuch" in err
    assert main(["loss.alpha", "loss.alpha=0.1,0.2"]) == 1
    assert "explain one value at a time" in capsys.readouterr().err
