"""One clear last line for every failed command: :func:`clear_errors` wraps an entry point's task.

A refusal or a bad input (a ``ValueError`` / ``OSError`` / unpickling error, or any error class of the suite,
raised by the suite's own code, whose message names the file or config key) ends the command with exit status 1
and the line ``<script>: error: <message>`` on stderr, without a traceback on the console; the traceback goes
to the run's log file (``<run>/<script>.log``) for whoever needs it. Anything else (an error the suite did not
foresee) prints its traceback first and then the same kind of last line, naming the exception and where it
was raised. ``HYDRA_FULL_ERROR=1`` and multirun jobs (a sweep records a failed trial and goes on) get the
exception as Hydra handles it.
"""

from __future__ import annotations

import functools
import logging
import os
import pickle
import sys
import traceback
from pathlib import Path
from typing import Callable, TypeVar

from omegaconf import DictConfig

T = TypeVar("T")

_SUITE = Path(__file__).resolve().parents[1]  # src/minklocpp
_PLUGINS = _SUITE.parent / "hydra_plugins"


def _in_suite(filename: str) -> bool:
    path = Path(filename).resolve()
    return any(root == path or root in path.parents for root in (_SUITE, _PLUGINS))


def is_expected(error: BaseException) -> bool:
    """Whether ``error`` is a refusal of the suite's own (its message is the explanation): a ValueError,
    OSError or unpickling error, or an error class defined by the suite, raised in the suite's code."""
    kind = type(error)
    ours = kind.__module__.split(".")[0] in ("minklocpp", "hydra_plugins")
    if not (ours or isinstance(error, (ValueError, OSError, pickle.UnpicklingError))):
        return False
    frames = traceback.extract_tb(error.__traceback__)
    return bool(frames) and _in_suite(frames[-1].filename)


def last_line(error: BaseException, prog: str) -> str:
    """The one line a failed command ends with."""
    message = " ".join(str(error).split()) or type(error).__name__
    if is_expected(error):
        return f"{prog}: error: {message}"
    frames = traceback.extract_tb(error.__traceback__)
    where = f" at {frames[-1].filename}:{frames[-1].lineno}" if frames else ""
    return f"{prog}: error: unexpected {type(error).__name__}{where}: {message} (the traceback above has the details)"


def _to_log_files(text: str) -> None:
    """Append ``text`` to the log files of the root logger (Hydra's ``<run>/<script>.log``) only."""
    record = logging.LogRecord("minklocpp", logging.ERROR, __file__, 0, text, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            try:
                handler.handle(record)
                handler.flush()
            except Exception:  # noqa: BLE001 - the console line below is what matters
                pass


def _multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except Exception:  # noqa: BLE001 - outside Hydra: a single run
        return False


def clear_errors(task: Callable[[DictConfig], T]) -> Callable[[DictConfig], T]:
    """Decorate an entry point's task function (under ``@hydra.main``): a failure exits with status 1 and
    ends with the one line of :func:`last_line` (see the module docstring)."""

    @functools.wraps(task)
    def run(cfg: DictConfig) -> T:
        try:
            return task(cfg)
        except Exception as error:
            if os.environ.get("HYDRA_FULL_ERROR") == "1" or _multirun():
                raise
            prog = Path(sys.argv[0]).name or "minklocpp"
            tb = "".join(traceback.format_exception(error))
            _to_log_files(tb)
            if not is_expected(error):
                print(tb, file=sys.stderr, end="")
            line = last_line(error, prog)
            _to_log_files(line)
            sys.stdout.flush()
            print(line, file=sys.stderr, flush=True)
            raise SystemExit(1) from None

    return run
