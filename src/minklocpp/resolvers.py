"""OmegaConf resolvers used by the configs (registered when the entry scripts import this module)."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf


def _mkdir(path: str) -> str:
    """``${mkdir:some/dir}``: the path, after creating the directory (for SQLite study files)."""
    Path(path).mkdir(parents=True, exist_ok=True)
    return path


def register() -> None:
    if not OmegaConf.has_resolver("mkdir"):
        OmegaConf.register_new_resolver("mkdir", _mkdir)


register()
