"""Reading run directories (the files of docs/run_directory.md): used by report.py and the notebooks.

A run's data module (same dataset, transforms and evaluation sets) is built from its config by
:func:`minklocpp.tasks.common.run_datamodule`, the config system's side."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from minklocpp.run_dir import RunDir


@dataclass
class Run:
    """One finished run: its config, results, diagnostics and (lazily) descriptors."""

    path: Path
    config: DictConfig
    results: dict
    diagnostics: dict | None = None
    history: list[dict] = field(default_factory=list)
    _descriptors: dict | None = field(default=None, repr=False)

    @property
    def descriptors(self) -> dict[str, np.ndarray]:
        """descriptors.npz as a dict of arrays."""
        if self._descriptors is None:
            with np.load(self.path / RunDir.DESCRIPTORS) as d:
                self._descriptors = {k: d[k] for k in d.files}
        return self._descriptors

    @property
    def seed(self) -> int | None:
        return self.config.get("seed")


def load_run(path: str | Path) -> Run:
    """Load a run directory written by train.py or eval.py (needs results.json)."""
    path = Path(path)
    res_path = path / RunDir.RESULTS
    if not res_path.is_file():
        raise FileNotFoundError(f"{path}: no {RunDir.RESULTS} (not a finished train/eval run)")
    cfg = OmegaConf.load(path / RunDir.CONFIG)
    hydra_yaml = path / RunDir.HYDRA_CONFIG
    launch_dir = OmegaConf.load(hydra_yaml).hydra.runtime.cwd if hydra_yaml.is_file() else None
    with open_dict(cfg):
        # the saved config refers to Hydra's runtime; outside Hydra the run directory stands in, and
        # relative paths are taken from the directory the run was launched in
        cfg.paths.output_dir = str(path.resolve())
        root = Path(str(cfg.paths.root_dir))
        if launch_dir and not root.is_absolute():
            cfg.paths.root_dir = str(Path(launch_dir) / root)
    diag = path / RunDir.DIAGNOSTICS
    hist = path / RunDir.HISTORY
    return Run(
        path,
        cfg,
        json.loads(res_path.read_text()),
        json.loads(diag.read_text()) if diag.is_file() else None,
        json.loads(hist.read_text()).get("epochs", []) if hist.is_file() else [],
    )


def find_runs(paths: list[str | Path]) -> list[Run]:
    """Every finished run at or below the given directories (single runs, multirun sweeps)."""
    found: dict[Path, Run] = {}
    for p in paths:
        p = Path(p)
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such directory")
        results = p / RunDir.RESULTS
        for res in sorted([results] if results.is_file() else p.glob("**/" + RunDir.RESULTS)):
            run_dir = res.parent
            if (run_dir / RunDir.CONFIG).is_file():
                found[run_dir.resolve()] = load_run(run_dir)
    return list(found.values())


def newest_run(log_dir: str | Path = "logs", task: str = "train") -> Path:
    """The most recently finished run directory under ``<log_dir>/<task>``."""
    cands = sorted(Path(log_dir, task).glob("**/" + RunDir.RESULTS), key=lambda p: p.stat().st_mtime)
    if not cands:
        raise FileNotFoundError(f"no finished run under {Path(log_dir, task)}; run `python src/train.py` first")
    return cands[-1].parent
