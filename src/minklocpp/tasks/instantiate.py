"""Building the objects of a config node: the one place where a constructor's ``ValueError`` becomes a
:class:`ConfigError` naming the full key.

Constructors check their own arguments and name each by its parameter name (:mod:`minklocpp.arguments`:
``batch_size must be >= 4, got 2``); they do not know where in a config they sit. :func:`build` knows the
node (``data.loader``), so it prefixes that key to every parameter the message names
(``data.loader.batch_size must be >= 4, got 2``); a node built inside another one (``data.benchmark.images``)
is named by the key Hydra reports for it.
"""

from __future__ import annotations

import inspect
import re
from typing import Any, TypeVar

import hydra
from hydra.errors import InstantiationException
from omegaconf import DictConfig, OmegaConf

T = TypeVar("T")


class ConfigError(ValueError):
    """A config value that cannot work, named by its full key."""


def _parameters(target: Any) -> list[str]:
    """The parameter names of ``target`` (a class or callable, or its dotted name); [] when it cannot be read."""
    try:
        obj = hydra.utils.get_object(target) if isinstance(target, str) else target
        return [p for p in inspect.signature(obj).parameters if p not in ("self", "args", "kwargs")]
    except (ImportError, AttributeError, TypeError, ValueError):
        return []


def config_error(key: str, error: Exception, target: Any = None) -> ConfigError:
    """``error`` of the object the node ``key`` configures (its class or dotted name ``target``), as a
    :class:`ConfigError`: each parameter name of ``target`` the message names (as a word of its own, not already
    part of a dotted key) becomes ``<key>.<parameter>``; a message that names none is prefixed ``<key>: ``, and
    one that names ``key`` already (a class that knows its place in the config) is kept as it is."""
    message = str(error)
    if re.search(rf"(?<![\w.]){re.escape(key)}[.:]", message):
        return ConfigError(message)
    names = sorted(_parameters(target), key=len, reverse=True)
    if names:
        pattern = re.compile(r"(?<![\w./])(" + "|".join(map(re.escape, names)) + r")(?!\w)")
        named = pattern.sub(lambda m: f"{key}.{m.group(1)}", message)
        if named != message:
            return ConfigError(named)
    return ConfigError(f"{key}: {message}")


def _failed_node(key: str, error: InstantiationException) -> tuple[str, str | None]:
    """(key, dotted target) of the node whose constructor raised, from Hydra's message (``Error in call to target
    '<target>'`` ... ``full_key: <key>``, relative to the node built or from the root of its config)."""
    text = str(error)
    target = re.search(r"Error in call to target '([^']+)'", text)
    where = re.search(r"full_key: (\S+)\s*$", text)
    full = where.group(1) if where else ""
    if full and full != key and not full.startswith(key + "."):
        full = f"{key}.{full}"
    return full or key, target.group(1) if target else None


def build(cfg: DictConfig, key: str, **objects: Any) -> Any:
    """The object the node ``key`` of ``cfg`` configures (``_target_``), with ``objects`` as further arguments
    passed as they are (``instantiate`` would turn a dataclass argument into a config).

    Raises:
        ConfigError naming the full key, for a ``ValueError`` of any constructor of the node (:func:`config_error`).
    """
    node = OmegaConf.select(cfg, key, throw_on_missing=True)
    if node is None:
        raise ConfigError(f"{key}: no such config node")
    try:
        if objects:
            return hydra.utils.instantiate(node, _partial_=True)(**objects)
        return hydra.utils.instantiate(node)
    except InstantiationException as e:
        if isinstance(e.__cause__, ValueError) and not isinstance(e.__cause__, ConfigError):
            where, target = _failed_node(key, e)
            raise config_error(where, e.__cause__, target) from None
        raise
    except ConfigError:
        raise
    except ValueError as e:  # raised by the constructor a partial calls
        raise config_error(key, e, node.get("_target_") if OmegaConf.is_dict(node) else None) from None


def build_option(
    cfg: DictConfig, key: str, expected: type[T], errors: tuple[type[Exception], ...] = (ValueError, TypeError)
) -> T | None:
    """The object the optional node ``key`` of ``cfg`` configures (an evaluation option: ``eval.verify``,
    ``eval.protocol``, ...), or None when the node is null.

    Raises:
        ConfigError naming the full key: a constructor's own ``errors`` (:func:`config_error`), or an object that
            is not an ``expected``.
    """
    node = OmegaConf.select(cfg, key, default=None)
    if node is None:
        return None
    try:
        built = hydra.utils.instantiate(OmegaConf.to_container(node, resolve=True), _convert_="all")
    except InstantiationException as e:
        if isinstance(e.__cause__, errors):
            where, target = _failed_node(key, e)
            raise config_error(where, e.__cause__, target) from None
        raise
    if not isinstance(built, expected):
        raise ConfigError(f"{key}: expected a {expected.__name__}, got {type(built).__name__}")
    return built
