"""The checkpoint contract: what a checkpoint holds beside the weights (:class:`CheckpointMeta`), how the
network is rebuilt from it (:func:`load_network`, :func:`build_network`), loading without running code,
relocatable paths inside it, the selection sidecar, and which checkpoint of a run directory its training
selected. Training writes it (``PlaceRecognitionModule.on_save_checkpoint``); evaluation, indexing and the
localiser read it, with no loss, optimizer or config system.

Trust model: a checkpoint is read with ``torch.load(weights_only=True)``, which only rebuilds tensors,
plain containers and numbers (plus the classes in :data:`SAFE_GLOBALS`); any other object in the pickle is
refused before it is created, so a crafted file cannot run code. The suite writes only such plain types
(see :func:`to_plain`), and every write is read back the same way (:mod:`minklocpp.training.checkpoint_guard`).
"""

from __future__ import annotations

import functools
import importlib
import json
import logging
import os
import pickle
import re
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minklocpp.run_dir import LAST_NAME, SELECTION_NAME, RunDir

log = logging.getLogger(__name__)

# Classes beyond torch's weights-only defaults (tensors, dict / OrderedDict / Counter, numbers, strings)
# that the suite's checkpoints may contain. None are needed: the suite stores configs and statistics as
# plain containers (to_plain), so this allow-list is deliberately empty; add a class here only if it is
# a plain-data class of this suite whose unpickling cannot run code.
SAFE_GLOBALS: tuple[type, ...] = ()

# the last checkpoint's name in a checkpoint folder (the run directory names its files: minklocpp.run_dir)
LAST = LAST_NAME
# the score in a checkpoint name: "epoch003-val_ar1_11.29.ckpt" (the separator keeps the metric name apart)
_SCORE_IN_NAME = re.compile(r"val_ar1_(-?\d+(?:\.\d+)?)")
_EPOCH_IN_NAME = re.compile(r"epoch(\d+)")
# path-valued fields of a ModelCheckpoint state
_PATH_FIELDS = ("best_model_path", "kth_best_model_path", "last_model_path")


class CheckpointError(RuntimeError):
    """A checkpoint file is missing, truncated or otherwise unreadable."""


class UnsafeCheckpointError(CheckpointError):
    """A checkpoint file holds objects that would run code or build arbitrary classes when loaded."""


def safe_load(path: str | os.PathLike, map_location: Any = "cpu", mmap: bool = False) -> dict:
    """Load a Lightning checkpoint with ``weights_only=True`` and the allow-list :data:`SAFE_GLOBALS`.

    Raises :class:`UnsafeCheckpointError` (nothing in the file is executed) for a file that holds other
    objects, :class:`CheckpointError` for a missing, truncated or non-checkpoint file; both name the file.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        with torch.serialization.safe_globals(list(SAFE_GLOBALS)):
            obj = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap)
    except pickle.UnpicklingError as e:
        reason = str(e).strip().splitlines()
        detail = next(
            (line.strip() for line in reason if "GLOBAL" in line or "Unsupported" in line), reason[0] if reason else ""
        )
        raise UnsafeCheckpointError(
            f"{path}: refused to load: it holds objects other than tensors and plain data ({detail}); "
            "loading it could run code, so it was not loaded (only checkpoints written by this suite, or "
            "other weights-only files, are accepted)"
        ) from None
    except (RuntimeError, EOFError, OSError, ValueError) as e:
        raise CheckpointError(
            f"{path}: unreadable checkpoint (truncated or damaged?): {str(e).strip().splitlines()[0]}"
        ) from None
    if not isinstance(obj, dict):
        raise CheckpointError(f"{path}: not a Lightning checkpoint (it holds a {type(obj).__name__}, not a dict)")
    return obj


# the only classes a checkpoint's stored model config may name: the suite's own network parts
MODEL_TARGET_PREFIXES = ("minklocpp.models.", "minklocpp.sparse.")


def check_model_config(config: Any, source: str | os.PathLike) -> None:
    """Refuse a stored model config that names anything but the suite's network classes.

    A weights-only checkpoint holds plain data, but its model config is instantiated; a ``_target_`` such
    as ``os.system`` would run. Every ``_target_`` must lie under :data:`MODEL_TARGET_PREFIXES`.

    Raises:
        UnsafeCheckpointError: naming ``source`` and the offending key and target.
    """

    def walk(node: Any, key: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                where = f"{key}.{k}" if key else str(k)
                if k == "_target_" and not (isinstance(v, str) and v.startswith(MODEL_TARGET_PREFIXES)):
                    raise UnsafeCheckpointError(
                        f"{source}: refused: its stored model config names {v!r} at {where}, which is not one of the "
                        f"suite's network classes ({', '.join(p + '*' for p in MODEL_TARGET_PREFIXES)}); "
                        "building it could run code"
                    )
                walk(v, where)
        elif isinstance(node, (list, tuple)):
            for i, v in enumerate(node):
                walk(v, f"{key}[{i}]")

    walk(config, "model")


def to_plain(obj: Any) -> Any:
    """``obj`` with numpy scalars / arrays, config containers (any other mapping or list-like) and paths
    turned into plain types that ``weights_only`` loading accepts; tensors and other values are kept."""
    if isinstance(obj, torch.Tensor):
        return obj
    if type(obj) in (dict, OrderedDict):
        out = type(obj)()
        for k, v in obj.items():
            out[to_plain(k)] = to_plain(v)
        return out
    if type(obj) in (list, tuple):
        return type(obj)(to_plain(v) for v in obj)
    # a config system's containers (a DictConfig / ListConfig: no dict, list or tuple): their resolved items
    if isinstance(obj, Mapping) and not isinstance(obj, dict):
        return {to_plain(k): to_plain(v) for k, v in obj.items()}
    if isinstance(obj, Sequence) and not isinstance(obj, (str, bytes, list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


# ----------------------------------------------------------------------------- the contract

META_KEY = "minklocpp"
"""The checkpoint entry that holds :class:`CheckpointMeta` (as a plain dict)."""


@dataclass(frozen=True)
class CheckpointMeta:
    """What a training checkpoint holds beside the weights, enough to rebuild and feed the network alone.

    Attributes:
        model_config: the model config (a tree of ``_target_`` nodes under :data:`MODEL_TARGET_PREFIXES`),
            built by :func:`build_network`; None in a file not written by the suite's training.
        modality_config: ``name``, ``use_cloud``, ``use_image``, ``primary`` (the descriptor that selects).
        input_config: how the model sees its input, ``minklocpp.data.input_pipeline.InputPipeline.to_dict()``
            (read with ``InputPipeline.from_dict``, which also reads the unversioned dicts written before it).
        descriptor_dims: descriptor name -> size.
        best_val_ar1: the best validation AR@1 of the primary descriptor so far (-inf: none yet).
    """

    model_config: dict | None = None
    modality_config: dict = field(default_factory=dict)
    input_config: dict = field(default_factory=dict)
    descriptor_dims: dict = field(default_factory=dict)
    best_val_ar1: float = float("-inf")

    @property
    def primary(self) -> str | None:
        return self.modality_config.get("primary")

    def to_dict(self) -> dict[str, Any]:
        return to_plain(
            {
                "model_config": self.model_config,
                "modality_config": self.modality_config,
                "input_config": self.input_config,
                "descriptor_dims": self.descriptor_dims,
                "best_val_ar1": float(self.best_val_ar1),
            }
        )

    @classmethod
    def from_checkpoint(cls, checkpoint: dict) -> "CheckpointMeta":
        """The entry :data:`META_KEY` of a loaded checkpoint (empty fields where it is absent)."""
        m = checkpoint.get(META_KEY) or {}
        best = m.get("best_val_ar1")
        return cls(
            m.get("model_config"),
            dict(m.get("modality_config") or {}),
            dict(m.get("input_config") or {}),
            dict(m.get("descriptor_dims") or {}),
            float(best) if best is not None else float("-inf"),
        )


def _build(node: Any) -> Any:
    """``node`` with every ``_target_`` mapping replaced by the object it names, children first (a
    ``_partial_: true`` node becomes a ``functools.partial``); only call after :func:`check_model_config`."""
    if isinstance(node, list):
        return [_build(v) for v in node]
    if not isinstance(node, dict):
        return node
    kwargs = {k: _build(v) for k, v in node.items() if k not in ("_target_", "_partial_")}
    if "_target_" not in node:
        return kwargs
    module, _, name = node["_target_"].rpartition(".")
    target = getattr(importlib.import_module(module), name)
    return functools.partial(target, **kwargs) if node.get("_partial_") else target(**kwargs)


def build_network(model_config: dict, source: str | os.PathLike = "model config") -> torch.nn.Module:
    """The network of a plain model config (``_target_`` / ``_partial_`` nodes, interpolations resolved).

    Every ``_target_`` is checked against :data:`MODEL_TARGET_PREFIXES` before anything is imported or built,
    so training and every reader of checkpoints build networks the same way, and only the suite's classes.
    Keys other than ``_target_`` / ``_partial_`` are keyword arguments."""
    check_model_config(model_config, source)
    return _build(to_plain(model_config))


def load_network(path: str | os.PathLike, map_location: Any = "cpu") -> tuple[torch.nn.Module, CheckpointMeta]:
    """The network a training checkpoint holds, with its weights, and the checkpoint's :class:`CheckpointMeta`.

    Raises:
        UnsafeCheckpointError: the file holds objects that would run code, or its model config names a
            class outside the suite's network classes (nothing is built).
        CheckpointError: missing, truncated or damaged file.
        ValueError: not written by the suite's training, or weights that do not fit the stored model config.
    """
    ckpt = safe_load(path, map_location=map_location)
    meta = CheckpointMeta.from_checkpoint(ckpt)
    if meta.model_config is None:
        raise ValueError(f"ckpt_path: {path} was not written by minklocpp's train.py (no stored model config)")
    net = build_network(meta.model_config, path)
    # the LightningModule's state dict: the network under "net.", the loss (no weights) beside it
    weights = {k[len("net.") :]: v for k, v in (ckpt.get("state_dict") or {}).items() if k.startswith("net.")}
    missing, unexpected = net.load_state_dict(weights, strict=False)
    if missing or unexpected:
        raise ValueError(
            f"ckpt_path: {path}: weights do not match the stored model config ({len(missing)} missing, "
            f"{len(unexpected)} unexpected keys)"
        )
    return net.eval(), meta


# ----------------------------------------------------------------------------- relocatable paths


def _model_checkpoint_states(checkpoint: dict) -> list[tuple[str, dict]]:
    return [
        (k, v)
        for k, v in (checkpoint.get("callbacks") or {}).items()
        if str(k).startswith("ModelCheckpoint") and isinstance(v, dict)
    ]


def relativize_paths(checkpoint: dict, ckpt_dir: str | os.PathLike) -> dict:
    """A copy of ``checkpoint`` whose ModelCheckpoint states name files inside ``ckpt_dir`` relative to it."""
    base = os.path.realpath(ckpt_dir)

    def rel(p: Any) -> Any:
        if not isinstance(p, str) or not p or not os.path.isabs(p):
            return p
        real = os.path.realpath(p)
        return os.path.relpath(real, base) if real == base or real.startswith(base + os.sep) else p

    out = dict(checkpoint)
    callbacks = dict(out.get("callbacks") or {})
    for key, state in _model_checkpoint_states(checkpoint):
        s = dict(state)
        s["dirpath"] = rel(s.get("dirpath"))
        for f in _PATH_FIELDS:
            s[f] = rel(s.get(f))
        if isinstance(s.get("best_k_models"), dict):
            s["best_k_models"] = {rel(k): v for k, v in s["best_k_models"].items()}
        callbacks[key] = s
    if callbacks:
        out["callbacks"] = callbacks
    return out


def absolutize_paths(checkpoint: dict, ckpt_dir: str | os.PathLike) -> dict:
    """``checkpoint`` (changed in place) with the ModelCheckpoint paths resolved against ``ckpt_dir``, the
    directory the file lies in now: relative paths are joined to it, and absolute ones under a stored
    ``dirpath`` that no longer exists (a moved run directory) are moved into it."""
    base = os.path.realpath(ckpt_dir)
    for _, state in _model_checkpoint_states(checkpoint):
        stored = state.get("dirpath")
        old = None
        if (
            isinstance(stored, str)
            and os.path.isabs(stored)
            and os.path.realpath(stored) != base
            and not os.path.isdir(stored)
        ):
            old = stored.rstrip(os.sep)

        def fix(p: Any) -> Any:
            if not isinstance(p, str) or not p:
                return p
            if not os.path.isabs(p):
                return os.path.realpath(os.path.join(base, p))
            if old and (p == old or p.startswith(old + os.sep)):
                return os.path.join(base, os.path.relpath(p, old))
            return p

        if isinstance(stored, str):
            state["dirpath"] = fix(stored) if not old else base
        for f in _PATH_FIELDS:
            state[f] = fix(state.get(f))
        if isinstance(state.get("best_k_models"), dict):
            state["best_k_models"] = {fix(k): v for k, v in state["best_k_models"].items()}
    return checkpoint


# ----------------------------------------------------------------------------- selection


def selection_from_checkpoint(checkpoint: dict) -> dict | None:
    """What the checkpoint's callbacks selected: the best file of the first monitored ModelCheckpoint
    (else of the first one), its score and monitor; None without a ModelCheckpoint state."""
    states = _model_checkpoint_states(checkpoint)
    monitored = [s for s in states if s[1].get("monitor")]
    for key, state in monitored + [s for s in states if not s[1].get("monitor")]:
        best = state.get("best_model_path")
        if not best:
            continue
        score = state.get("best_model_score")
        score = float(score) if score is not None else None
        mode = "max" if "'mode': 'max'" in key else "min"
        return {
            "selected": Path(best).name,
            "monitor": state.get("monitor"),
            "mode": mode,
            "score": score,
            "epoch": checkpoint.get("epoch"),
            "global_step": checkpoint.get("global_step"),
        }
    return None


def score_from_name(name: str) -> float | None:
    """The validation score in a checkpoint file name (``epoch003-val_ar1_11.29.ckpt`` -> 11.29), or None."""
    m = _SCORE_IN_NAME.search(name)
    return float(m.group(1)) if m else None


def _from_names(ckpt_dir: Path) -> Path | None:
    """The selected checkpoint judged by file names alone: the only non-last one, else the best score
    in the names (``val_ar1_<score>``), else the highest epoch."""
    cands = sorted(p for p in ckpt_dir.glob("*.ckpt") if p.name != LAST)
    if not cands:
        return None
    if len(cands) == 1:
        return cands[0]
    scored = [(score_from_name(p.name), p) for p in cands]
    if all(s is not None for s, _ in scored):
        return max(scored, key=lambda t: t[0])[1]

    def epoch(p: Path) -> int:
        m = _EPOCH_IN_NAME.search(p.name)
        return int(m.group(1)) if m else -1

    return max(cands, key=epoch)


def selected_in_run(run_dir: str | os.PathLike) -> Path:
    """The checkpoint a run's training selected: from ``checkpoints/selection.json``, else from the callback
    state in ``last.ckpt`` (loaded safely), else from the checkpoint file names; ``last.ckpt`` if nothing
    else. A damaged ``last.ckpt`` is only needed when neither the sidecar nor the names decide."""
    ckpt_dir = Path(run_dir) / RunDir.CHECKPOINTS
    if not ckpt_dir.is_dir():
        raise FileNotFoundError(f"{run_dir}: no checkpoints/ directory (not a training run directory)")
    sidecar = ckpt_dir / SELECTION_NAME
    if sidecar.is_file():
        try:
            name = json.loads(sidecar.read_text()).get("selected")
        except (OSError, ValueError) as e:
            log.warning("%s unreadable (%s); looking at the checkpoints themselves", sidecar, e)
            name = None
        if name and (ckpt_dir / Path(name).name).is_file():
            return ckpt_dir / Path(name).name
    last = ckpt_dir / LAST
    if last.is_file():
        try:
            sel = selection_from_checkpoint(absolutize_paths(safe_load(last, mmap=True), ckpt_dir))
        except UnsafeCheckpointError:
            raise
        except CheckpointError as e:
            log.warning("%s; choosing the selected checkpoint by its file name", e)
            sel = None
        if sel and (ckpt_dir / sel["selected"]).is_file():
            return ckpt_dir / sel["selected"]
    by_name = _from_names(ckpt_dir)
    if by_name is not None:
        return by_name
    if last.is_file():
        return last
    raise FileNotFoundError(f"{ckpt_dir}: no checkpoint files")
