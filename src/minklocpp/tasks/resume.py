"""Resuming a training run from its own config.

``ckpt_path=<run dir> | <run>/checkpoints/<file>.ckpt | last`` continues the run with the config saved in
``<run>/.hydra/config.yaml``; overrides on the resume command line that would change that config are
refused with a diff, unless ``resume_allow_overrides=true`` (the change is then written to the run's
config and recorded in ``<run>/resume_overrides.yaml``). Locations (``paths.*``) and how this machine runs
the job (``threads``, progress bar) may change without it; they are recorded too. A finished run (``results.json`` or
``finished.json``) is never resumed, so its results are never overwritten.
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf, open_dict

from minklocpp.checkpoints import safe_load
from minklocpp.run_dir import RunDir
from minklocpp.tasks.overrides import command_line_overrides, override_key

log = logging.getLogger(__name__)

# keys of the command line that steer the resume itself, not the run
RESUME_KEYS = {"ckpt_path", "resume_allow_overrides"}
# keys that differ between launches by construction (Hydra's output directory)
_IGNORED = {"ckpt_path", "resume_allow_overrides", "paths.output_dir"}
# where things are on this machine, and how it runs here: taken from the resume command line without a
# refusal (a moved log or data folder, another machine), and recorded like any other change
LOCATION_PREFIXES = ("paths.",)
# (the element cache's budget changes no batch: tests/data/test_element_cache.py)
RUNTIME_KEYS = {"threads", "trainer.enable_progress_bar", "trainer.enable_model_summary", "data.loader.cache_mb"}


def is_location(key: str) -> bool:
    """A key that says where files are or how this machine runs the job, not what the run computes."""
    return key in RUNTIME_KEYS or key.startswith(LOCATION_PREFIXES)


class ResumeError(RuntimeError):
    """A resume request that cannot be honoured (finished run, changed config, no run directory...)."""


@dataclass
class Resume:
    """A resolved resume: the run directory, the checkpoint to continue from, the run's config."""

    run_dir: Path
    ckpt: Path
    cfg: DictConfig
    checkpoint: dict
    # allowed changes to the run's config (key -> (old, new)) and the overrides that made them
    changes: dict[str, tuple[Any, Any]] = field(default_factory=dict)
    overrides: list[str] = field(default_factory=list)

    def record(self) -> None:
        """Write the allowed changes into the run directory (call once the new config is known to work)."""
        if self.changes:
            _record(self.run_dir, self.overrides, self.changes, self.cfg)


def newest_unfinished_run(log_dir: str | os.PathLike, task_name: str = "train") -> Path:
    """The most recently written run under ``<log_dir>/<task>/`` that has ``checkpoints/last.ckpt`` and is
    not finished."""
    root = Path(log_dir, task_name)
    cands = sorted(root.glob("**/" + RunDir.LAST), key=lambda p: p.stat().st_mtime)
    unfinished = [c.parent.parent for c in cands if not RunDir(c.parent.parent).is_finished()]
    if not unfinished:
        skipped = len(cands) - len(unfinished)
        raise ResumeError(
            f"ckpt_path=last: no unfinished run with {RunDir.LAST} under {root}"
            + (f" ({skipped} finished run(s) skipped: they are not resumed)" if skipped else "")
        )
    return unfinished[-1]


def locate(spec: str, log_dir: str | os.PathLike, task_name: str = "train") -> tuple[Path, Path]:
    """``(run_dir, checkpoint)`` of a resume request (``last``, a run directory, or a .ckpt in one)."""
    if spec == "last":
        run = newest_unfinished_run(log_dir, task_name)
        return run, run / RunDir.LAST
    p = Path(spec)
    if p.is_dir():
        ckpt = p / RunDir.LAST
        if not ckpt.is_file():
            raise ResumeError(f"ckpt_path={spec}: no {RunDir.LAST} in this run directory")
        return p, ckpt
    if p.is_file():
        run = p.parent.parent
        if p.parent.name != RunDir.CHECKPOINTS or not (run / RunDir.CONFIG).is_file():
            raise ResumeError(
                f"ckpt_path={spec}: not inside a run directory "
                "(<run>/checkpoints/*.ckpt next to <run>/.hydra/config.yaml), "
                "so there is no config to resume with; to evaluate it use eval.py"
            )
        return run, p
    raise ResumeError(f"ckpt_path={spec}: neither a checkpoint file, a run directory, nor `last`")


# ----------------------------------------------------------------------------- config diff


def flatten(node: Any, prefix: str = "") -> dict[str, Any]:
    """Leaf values of a (plain or OmegaConf) container by dotted key, interpolations unresolved; lists are leaves."""
    if OmegaConf.is_config(node):
        node = OmegaConf.to_container(node, resolve=False)
    out: dict[str, Any] = {}
    if isinstance(node, dict):
        if not node and prefix:
            out[prefix] = {}
        for k, v in node.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    else:
        out[prefix] = node
    return out


_MISSING = object()


def config_diff(old: dict[str, Any], new: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """``key -> (old, new)`` over flattened configs (a missing side is :data:`_MISSING`), ignoring the
    keys that steer the resume."""
    keys = sorted((set(old) | set(new)) - _IGNORED)
    return {
        k: (old.get(k, _MISSING), new.get(k, _MISSING)) for k in keys if old.get(k, _MISSING) != new.get(k, _MISSING)
    }


def format_diff(diff: dict[str, tuple[Any, Any]]) -> str:
    def show(v: Any) -> str:
        return "(absent)" if v is _MISSING else json.dumps(v, default=str)

    return "\n".join(f"  {k}: {show(a)} -> {show(b)}" for k, (a, b) in diff.items())


def resume_overrides() -> list[str]:
    """The task overrides of the running Hydra app, less the resume keys."""
    return [o for o in command_line_overrides() if override_key(o) not in RESUME_KEYS]


def _merge_overrides(base: list[str], extra: list[str]) -> list[str]:
    """``base`` with every key given again in ``extra`` replaced by ``extra``'s entry, then the new keys."""
    extra_by_key = {override_key(o): o for o in extra}
    merged = [extra_by_key.pop(override_key(o), o) for o in base]
    return merged + list(extra_by_key.values())


def _compose(config_name: str, overrides: list[str]) -> dict[str, Any]:
    from hydra import compose

    return flatten(compose(config_name=config_name, overrides=overrides))


def resume_changes(
    saved: DictConfig, original_overrides: list[str], new_overrides: list[str], config_name: str = "train"
) -> dict[str, tuple[Any, Any]]:
    """What ``new_overrides`` would change in the run's saved config: the keys where composing the run's
    original overrides plus the new ones differs from composing the original ones alone (so edits to the
    config files since the run do not count), with their values taken against ``saved``."""
    if not new_overrides:
        return {}
    base = _compose(config_name, [o for o in original_overrides if override_key(o) not in RESUME_KEYS])
    changed = _compose(
        config_name,
        _merge_overrides([o for o in original_overrides if override_key(o) not in RESUME_KEYS], new_overrides),
    )
    effect = config_diff(base, changed)
    saved_flat = flatten(saved)
    diff = {}
    for key, (_, new) in effect.items():
        old = saved_flat.get(key, _MISSING)
        if old != new:
            diff[key] = (old, new)
    return diff


def apply_changes(saved: DictConfig, diff: dict[str, tuple[Any, Any]]) -> DictConfig:
    """A copy of ``saved`` with the diff's new values set (and keys absent on the new side removed)."""
    cfg = OmegaConf.create(OmegaConf.to_container(saved, resolve=False))
    for key, (_, new) in diff.items():
        if new is _MISSING:
            parent, _, leaf = key.rpartition(".")
            node = OmegaConf.select(cfg, parent) if parent else cfg
            if node is not None and leaf in node:
                del node[leaf]
        else:
            OmegaConf.update(cfg, key, new, merge=False, force_add=True)
    return cfg


def _record(run_dir: Path, overrides: list[str], diff: dict[str, tuple[Any, Any]], new_cfg: DictConfig) -> None:
    """Write the allowed change: resume_overrides.yaml (appended), .hydra/config.yaml (the config the run
    now uses; the first one is kept as config.initial.yaml) and .hydra/overrides.yaml."""
    new_cfg = new_cfg.copy()
    with open_dict(new_cfg):
        # as Hydra saves it: the output directory is the launch's, the resume keys are unset
        new_cfg.paths.output_dir = "${hydra:runtime.output_dir}"
        new_cfg.ckpt_path = None
        new_cfg.resume_allow_overrides = False
    run = RunDir(run_dir)
    entry = {
        "time": _dt.datetime.now().isoformat(timespec="seconds"),
        "overrides": list(overrides),
        "changes": {
            k: {"old": None if a is _MISSING else a, "new": None if b is _MISSING else b} for k, (a, b) in diff.items()
        },
    }
    ov_path = run / RunDir.OVERRIDES
    original = list(OmegaConf.load(ov_path)) if ov_path.is_file() else []
    merged = _merge_overrides([str(o) for o in original], overrides)
    run.record_resume(entry, OmegaConf.to_yaml(new_cfg), yaml.safe_dump(merged))


def prepare_resume(cfg: DictConfig, config_name: str = "train") -> Resume:
    """Resolve ``cfg.ckpt_path`` to a run and build the config to continue it with (see the module doc).

    Raises :class:`ResumeError` for a finished run, a run without its saved config, or overrides that
    change the config without ``resume_allow_overrides=true``."""
    run_dir, ckpt = locate(str(cfg.ckpt_path), cfg.paths.log_dir, cfg.get("task_name", "train"))
    run_dir = run_dir.resolve()
    ckpt = ckpt.resolve()
    which = RunDir(run_dir).finished_by()
    if which is not None:
        raise ResumeError(
            f"ckpt_path={cfg.ckpt_path}: the run {run_dir} is finished ({which}); it is not resumed, so its "
            "results stay as they are. Evaluate it with eval.py, or start a new run."
        )
    saved_path = run_dir / RunDir.CONFIG
    if not saved_path.is_file():
        raise ResumeError(f"ckpt_path={cfg.ckpt_path}: {saved_path} is missing, so the run's config is unknown")
    checkpoint = safe_load(ckpt, mmap=True)
    saved = OmegaConf.load(saved_path)
    ov_path = run_dir / RunDir.OVERRIDES
    original = [str(o) for o in OmegaConf.load(ov_path)] if ov_path.is_file() else []
    new = command_line_overrides()
    try:
        diff = resume_changes(saved, original, new, config_name)
    except Exception as e:  # noqa: BLE001 - composition errors of the user's overrides
        raise ResumeError(
            f"ckpt_path={cfg.ckpt_path}: cannot check the overrides {new} against the run's config: {e}"
        ) from e
    allowed = bool(cfg.get("resume_allow_overrides", False))
    refused = {k: v for k, v in diff.items() if not is_location(k)}
    if refused and not allowed:
        raise ResumeError(
            f"ckpt_path={cfg.ckpt_path}: resuming {run_dir} with overrides that change its config ({saved_path}):\n"
            f"{format_diff(refused)}\n"
            "A resumed run keeps its own config. Drop these overrides (they are not needed to resume), "
            "start a new run, "
            f"or pass resume_allow_overrides=true to apply them (recorded in {run_dir / RunDir.RESUME_RECORD})."
        )
    run_cfg = apply_changes(saved, diff) if diff else OmegaConf.create(OmegaConf.to_container(saved, resolve=False))
    if diff:
        log.warning("changing the config of %s on resume:\n%s", run_dir, format_diff(diff))
    with open_dict(run_cfg):
        run_cfg.paths.output_dir = str(run_dir)
        run_cfg.ckpt_path = str(ckpt)
        run_cfg.resume_allow_overrides = allowed
    OmegaConf.set_struct(run_cfg, True)
    return Resume(run_dir, ckpt, run_cfg, checkpoint, diff, new)


# ----------------------------------------------------------------------------- architecture


def check_weights_fit(
    model_state: dict, ckpt_state: dict, ckpt: Path, changed_keys: list[str] | None = None, limit: int = 5
) -> None:
    """Raise :class:`ResumeError` with a readable summary if the checkpoint's weights do not fit the model
    (missing / unexpected keys, shape mismatches), instead of a raw state_dict error."""
    missing = [k for k in model_state if k not in ckpt_state]
    unexpected = [k for k in ckpt_state if k not in model_state]
    shapes = [
        (k, tuple(ckpt_state[k].shape), tuple(v.shape))
        for k, v in model_state.items()
        if k in ckpt_state
        and hasattr(v, "shape")
        and hasattr(ckpt_state[k], "shape")
        and tuple(ckpt_state[k].shape) != tuple(v.shape)
    ]
    if not (missing or unexpected or shapes):
        return
    lines = [
        f"the checkpoint {ckpt} does not fit the model of this config: "
        f"{len(missing)} missing, {len(unexpected)} unexpected and {len(shapes)} differently shaped weights"
    ]
    lines += [f"  shape {k}: checkpoint {a} vs model {b}" for k, a, b in shapes[:limit]]
    lines += [f"  missing in the checkpoint: {k}" for k in missing[:limit]]
    lines += [f"  not in the model: {k}" for k in unexpected[:limit]]
    model_keys = [k for k in (changed_keys or []) if k.split(".")[0] in ("model", "modality")]
    if model_keys:
        lines.append(
            f"The architecture changed on resume ({', '.join(model_keys)}): "
            "a run cannot continue with another network; start a new run."
        )
    else:
        lines.append("The network was built from the run's config; the model code may have changed since the run.")
    raise ResumeError("\n".join(lines))
