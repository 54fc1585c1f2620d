"""Every command the README and docs/ give for a Hydra entry script composes as written.

The commands are read from the Markdown files themselves (``python src/<script>.py <overrides>``, continuation
lines joined), so a renamed group, option or key breaks this test, not a reader. A command is composed in
process with the script's primary config (no training, no data read); a multirun (``a,b,c``) is composed as
its first combination, with every swept option checked to exist. Placeholders a reader fills in (``<run>``,
``...``, ``[optional]``, ``a | b``) are skipped: what they stand for cannot be composed.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from tinydata import CONF, REPO

# the entry scripts run by @hydra.main and their primary configs (src/<script>.py)
PRIMARY = {
    "train": "train",
    "eval": "eval",
    "baseline": "baseline",
    "prepare": "prepare",
    "validate": "prepare",
    "index": "index_build",
    "export": "export",
}
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
COMMAND = re.compile(r"python src/(\w+)\.py(.*)")
PLACEHOLDER = re.compile(r"<[^>]*>|\.\.\.|\[[a-z_./]+=|\s\|\s|^\[|\s\[")


def _commands() -> list[tuple[str, str, str]]:
    """(where, script, the arguments) of every Hydra entry-script command in the docs, continuations joined."""
    found = []
    for doc in DOCS:
        lines = doc.read_text(encoding="utf-8").splitlines()
        i = 0
        while i < len(lines):
            text, start = lines[i], i
            while text.rstrip().endswith("\\") and i + 1 < len(lines):
                i += 1
                text = text.rstrip()[:-1] + " " + lines[i].strip()
            i += 1
            for m in COMMAND.finditer(text):
                script, rest = m.group(1), m.group(2)
                if script not in PRIMARY:
                    continue
                rest = re.split(r"`|\s#|\s->\s|;|\)\s|\s&&\s", rest)[0].strip()
                found.append((f"{doc.relative_to(REPO)}:{start + 1}", script, rest))
    return found


def _runs(args: str) -> list[list[str]] | None:
    """The override lists one command composes, or None when the command holds a placeholder or a flag that is
    not an override (``--explain``, ``--cfg``). A multirun composes its first combination; every other value of
    a swept config group must name an option file of that group (checked by :func:`_swept_options`)."""
    if PLACEHOLDER.search(" " + args):
        return None
    try:
        words = shlex.split(args)
    except ValueError:  # an unbalanced quote: a fragment of prose, not a command
        return None
    words = [w for w in words if w not in ("-m", "--multirun")]
    overrides, search = [], []
    it = iter(words)
    for w in it:
        if w == "--config-dir":
            search.append(f"file://{REPO / next(it)}")
        elif w.startswith("-"):
            return None
        else:
            overrides.append(w)
    if search:
        overrides.append(f"hydra.searchpath=[{','.join(search)}]")
    return [[_sweep_values(o)[0] for o in overrides]]


def _sweep_values(override: str) -> list[str]:
    """``key=a,b`` -> [``key=a``, ``key=b``]; lists (``[a,b]``) and single values stay one override."""
    key, sep, value = override.partition("=")
    if not sep or value.startswith("[") or "," not in value:
        return [override]
    return [f"{key}={v}" for v in value.split(",")]


def _swept_options(args: str) -> list[tuple[str, str]]:
    """(group, option) of every value a multirun sweeps over a config group (``baseline=hog,fused``)."""
    out = []
    for word in shlex.split(args):
        key, sep, value = word.partition("=")
        if sep and "," in value and not value.startswith("[") and (CONF / key.lstrip("+")).is_dir():
            out += [(key.lstrip("+"), v) for v in value.split(",")]
    return out


COMMANDS = _commands()
COMPOSABLE: dict[tuple[str, str], str] = {}  # (script, arguments) -> the first doc line giving it
for _where, _script, _args in COMMANDS:
    if _runs(_args) is not None:
        COMPOSABLE.setdefault((_script, _args), _where)


def test_the_docs_give_commands_to_compose():
    """The reader finds the commands (a change of the docs' wording must not silently empty this test)."""
    assert len(COMMANDS) >= 60, COMMANDS
    scripts = {script for script, _ in COMPOSABLE}
    assert {"train", "eval", "baseline", "prepare", "validate"} <= scripts, scripts
    assert len(COMPOSABLE) >= 35, len(COMPOSABLE)
    assert any(_swept_options(args) for _, args in COMPOSABLE)


def test_a_renamed_option_would_be_caught(tmp_path):
    """The check can fail: an option that does not exist does not compose."""
    with pytest.raises(Exception, match="no_such_fusion"):
        _compose("train", ["fusion=no_such_fusion"], tmp_path)
    with pytest.raises(Exception, match="no_such_key"):
        _compose("train", ["loss.no_such_key=1"], tmp_path)


def _compose(script: str, overrides: list[str], tmp_path: Path):
    GlobalHydra.instance().clear()
    extra = [f"paths.output_dir={tmp_path}"] if script != "prepare" else []
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        return compose(PRIMARY[script], overrides=overrides + extra)


CASES = [(where, script, args) for (script, args), where in COMPOSABLE.items()]


@pytest.mark.parametrize("where,script,args", CASES, ids=[f"{w}:{s}" for w, s, _ in CASES])
def test_the_command_composes(where, script, args, tmp_path):
    for overrides in _runs(args):
        try:
            _compose(script, overrides, tmp_path)
        except Exception as e:  # noqa: BLE001 - the message names the command and the doc line
            pytest.fail(f"{where}: python src/{script}.py {args}\n  overrides {overrides}\n  {type(e).__name__}: {e}")
    missing = [f"{g}={o}" for g, o in _swept_options(args) if not (CONF / g / f"{o}.yaml").is_file()]
    assert not missing, f"{where}: python src/{script}.py {args}: no such option {missing}"
