"""Where each value of a composed config came from: ``python src/explain.py loss.alpha [overrides ...]``.

The composition is Hydra's own: the defaults list Hydra computes for the config and the command line
(``hydra._internal.defaults_list.create_defaults_list``, the list ``--info defaults`` prints, ``_self_``
placed where each file puts it), each entry loaded as Hydra loads it (``ConfigLoaderImpl._load_single_config``:
the file embedded at its package, ``# @package _global_`` at the root), then the command line's value overrides
applied one at a time as Hydra applies them. A step *sets* a key when its content holds the key (or a non-mapping
value at one of the key's ancestors, which replaces the subtree); the last step that sets it wins. The final
value is read from the config Hydra composes from that same list.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from hydra import initialize_config_dir
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra._internal.defaults_list import create_defaults_list
from hydra.core.default_element import ResultDefault
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.types import Override
from hydra.errors import HydraException
from omegaconf import OmegaConf

CONF = Path(__file__).resolve().parents[3] / "conf"
COMMAND_LINE = "command line"
_ABSENT = object()  # a key a step or the composed config does not hold


@dataclass(frozen=True)
class Step:
    """One step of the composition: a config file at its package, or one override of the command line.
    ``content`` is the step's contribution as plain containers rooted at the config's root."""

    source: str
    package: str
    content: dict
    override: Override | None = None


@dataclass(frozen=True)
class Setting:
    """A step that sets a key: where (``source``), the key as written there, and the value it writes."""

    source: str
    written: str
    value: Any


@dataclass(frozen=True)
class Explanation:
    """A key of the composed config: its final (unresolved) value, the resolved one where it differs and can
    be resolved, and every step that sets it in composition order (the winner last)."""

    key: str
    value: Any
    resolved: Any
    settings: tuple[Setting, ...]


def _source_name(default: ResultDefault, path: str, cwd: Path) -> str:
    """``conf/preset/cpu.yaml`` for a file of a config directory, ``pkg://hydra.conf/...`` for Hydra's own."""
    if path.startswith("file://"):
        file = Path(path[len("file://") :]) / f"{default.config_path}.yaml"
        try:
            return str(file.resolve().relative_to(cwd))
        except ValueError:
            return str(file)
    if path.startswith("structured://"):
        return f"structured://{default.config_path}"
    return f"{path}/{default.config_path}.yaml"


@dataclass(frozen=True)
class Composition:
    """The steps of a composition in Hydra's order, and the config they compose: as unresolved plain containers
    (``plain``, Hydra's own ``hydra`` node included) and as the DictConfig Hydra made (``cfg``, to resolve)."""

    steps: list[Step]
    plain: dict
    cfg: Any


def composition(config_name: str, overrides: Sequence[str], config_dir: Path = CONF) -> Composition:
    """The composition of ``config_name`` with the command line ``overrides``, as Hydra makes it."""
    cwd = Path.cwd().resolve()
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(Path(config_dir).resolve()), version_base="1.3", job_name="explain"):
        loader = GlobalHydra.instance().config_loader()
        assert isinstance(loader, ConfigLoaderImpl), type(loader)
        parsed, repo = loader._parse_overrides_and_create_caching_repo(config_name, list(overrides))
        sweeps = [o.input_line for o in parsed if o.is_sweep_override()]
        if sweeps:
            raise ValueError(f"explain one value at a time: the overrides {sweeps} sweep several")
        defaults = create_defaults_list(
            repo=repo, config_name=config_name, overrides_list=parsed, prepend_hydra=True, skip_missing=False
        )
        steps = []
        for default in defaults.defaults:
            loaded = loader._load_single_config(default=default, repo=repo)
            content = OmegaConf.to_container(loaded.config, resolve=False)
            steps.append(Step(_source_name(default, loaded.path, cwd), default.package or "", content))
        cfg = loader._compose_config_from_defaults_list(defaults=defaults.defaults, repo=repo)
        OmegaConf.set_struct(cfg, True)  # as Hydra does before it applies the command line
        OmegaConf.set_readonly(cfg.hydra, False)
        for override in defaults.config_overrides:
            ConfigLoaderImpl._apply_overrides_to_config([override], cfg)
            value = (
                None
                if override.is_delete()
                else OmegaConf.to_container(OmegaConf.create({"v": override.value()}), resolve=False)["v"]
            )
            content: dict = {}
            _put(content, override.key_or_group.split("."), value)
            steps.append(Step(COMMAND_LINE, "", content, override))
        return Composition(steps, OmegaConf.to_container(cfg, resolve=False), cfg)


def _put(tree: dict, parts: list[str], value: Any) -> None:
    for part in parts[:-1]:
        tree = tree.setdefault(part, {})
    tree[parts[-1]] = value


def _walk(tree: Any, parts: Sequence[str]) -> tuple[int, Any]:
    """How many of ``parts`` lead through mappings of ``tree``, and the value reached (``_ABSENT`` where a part
    is missing from a mapping)."""
    node = tree
    for i, part in enumerate(parts):
        if not isinstance(node, dict):
            return i, node
        if part not in node:
            return i, _ABSENT
        node = node[part]
    return len(parts), node


def leaves(tree: Any, prefix: str = "") -> list[str]:
    """The dotted keys of the non-mapping values (and empty mappings) of ``tree``, in its order."""
    if not isinstance(tree, dict) or not tree:
        return [prefix] if prefix else []
    out = []
    for k, v in tree.items():
        out += leaves(v, f"{prefix}.{k}" if prefix else str(k))
    return out


def _setting(step: Step, key: str) -> Setting | None:
    parts = key.split(".")
    depth, value = _walk(step.content, parts)
    if value is _ABSENT or depth == 0:
        return None
    written = ".".join(parts[:depth])
    if step.override is not None:
        if step.override.is_delete():
            return Setting(COMMAND_LINE, f"~{step.override.key_or_group}", _ABSENT)
        return Setting(COMMAND_LINE, step.override.input_line or written, value)
    if step.package and (written == step.package or written.startswith(step.package + ".")):
        written = written[len(step.package) + 1 :] or written
    return Setting(step.source, written, value)


def _under(key: str, prefix: str) -> bool:
    return not prefix or key == prefix or key.startswith(prefix + ".")


def explain(
    keys: Sequence[str], config_name: str = "train", overrides: Sequence[str] = (), config_dir: Path = CONF
) -> list[Explanation]:
    """Every key of the composed config under each of ``keys`` (a key or a prefix such as ``data.loader``):
    its final value and the steps that set it. Raises ValueError naming a key the composition never sets."""
    made = composition(config_name, overrides, config_dir)
    steps, composed = made.steps, made.plain
    out: list[Explanation] = []
    for prefix in keys:
        found = [k for k in leaves(composed) if _under(k, prefix)]
        mappings = {".".join(k.split(".")[:i]) for k in found for i in range(1, len(k.split(".")))}
        for step in steps:  # and the keys a step sets that the composed config does not hold (deleted, replaced)
            found += [k for k in leaves(step.content) if _under(k, prefix) and k not in found and k not in mappings]
        if not found:
            close = difflib.get_close_matches(prefix, leaves(composed), n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ValueError(f"{config_name}.yaml composed with {list(overrides)} has no key '{prefix}'{hint}")
        for key in found:
            settings = tuple(s for s in (_setting(step, key) for step in steps) if s is not None)
            depth, value = _walk(composed, key.split("."))
            if depth < len(key.split(".")):
                value = _ABSENT
            out.append(Explanation(key, value, _resolve(made.cfg, key, value), settings))
    return out


def _resolve(cfg: Any, key: str, raw: Any) -> Any:
    """The resolved value of ``key`` where it holds an interpolation that resolves here, else ``_ABSENT``."""
    if raw is _ABSENT or "${" not in str(raw):
        return _ABSENT
    try:
        value = OmegaConf.select(cfg, key, throw_on_missing=True)
        return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value
    except Exception:  # an interpolation needing the run (hydra:runtime...) or a missing value: shown raw
        return _ABSENT


def _show(value: Any) -> str:
    if value is _ABSENT:
        return "(not in the composed config)"
    if isinstance(value, str):
        return value if value else "''"
    if isinstance(value, (dict, list)):
        return OmegaConf.to_yaml(OmegaConf.create({"v": value})).strip()[3:].strip() if value else str(value)
    return "null" if value is None else str(value).lower() if isinstance(value, bool) else str(value)


def format_explanations(explanations: Sequence[Explanation]) -> str:
    """``key = value`` and one line per step that sets it, the winner marked ``<- final``."""
    lines = []
    for e in explanations:
        width = max((len(s.source) for s in e.settings), default=0)
        resolved = "" if e.resolved is _ABSENT else f"  (-> {_show(e.resolved)})"
        lines.append(f"{e.key} = {_show(e.value)}{resolved}")
        for i, s in enumerate(e.settings):
            if s.value is _ABSENT:
                text = f"{s.written} (deleted)"
            elif s.source == COMMAND_LINE:
                text = s.written
            else:
                text = f"{s.written}: {_show(s.value)}"
            last = "    <- final" if i == len(e.settings) - 1 and e.value is not _ABSENT else ""
            lines.append(f"  {s.source:<{width}}  {text}{last}")
    return "\n".join(lines)


def main(argv: Sequence[str], config_name: str = "train", prog: str = "explain.py") -> int:
    """The command line: keys (no ``=``) and Hydra overrides (``a=b``, ``+a=b``, ``~a``, ``group=option``)."""
    parser = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("-cn", "--config-name", default=config_name, help="the entry config (train, eval, ...)")
    parser.add_argument("-cd", "--config-dir", type=Path, default=CONF, help="the config directory")
    parser.add_argument("args", nargs="+", metavar="KEY|OVERRIDE", help="keys to explain, then overrides")
    ns = parser.parse_args(list(argv))
    keys = [a for a in ns.args if "=" not in a and not a.startswith("~")]
    overrides = [a for a in ns.args if a not in keys]
    if not keys:
        parser.error("name a key to explain, e.g. loss.alpha (an argument without '=')")
    try:
        print(format_explanations(explain(keys, ns.config_name, overrides, ns.config_dir)))
    except (ValueError, HydraException) as error:
        print(f"{prog}: error: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    return 0
