"""The intra-op thread count that the cores other processes leave free allow (``threads: auto``).

Why: torch's OpenMP (libgomp) splits every parallel op statically over its threads and waits at the end of
it for the slowest. When another process holds one of two cores, the thread sharing that core runs in
scheduler time slices and every op waits for it; the sparse convolutions run hundreds of small ops per
step, so two threads then run 2-15x slower than one (README, Speed). Passive waiting avoids part of it but
costs 3.2x on an idle machine; one thread avoids all of it but halves the idle speed. So ``auto`` measures:
how many of this process's cores (its affinity) were busy with other processes' work — the CPU time of
those cores in ``/proc/stat`` less this process's own — and uses the cores left, at least one.
:func:`choose_threads` at start (a short sample), :class:`AdaptiveThreads` during training (over the last
``every_n_batches`` batches, so no sampling pause) follow the machine as it changes.

Descriptors and gradients do not depend on the thread count beyond fp32 summation order
(tests/test_threading.py); a run that must be bitwise reproducible fixes ``threads=<n>``.
"""

from __future__ import annotations

import logging
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import torch

log = logging.getLogger(__name__)

# other processes using more than this many cores take a core away (background noise stays below it)
MARGIN = 0.25


@dataclass(frozen=True)
class CpuSample:
    """CPU time counters at ``time`` (monotonic s).

    ``busy``: seconds of all processes on ``cores`` cores; ``own``: seconds of this process."""

    time: float
    busy: float
    own: float
    cores: int


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def cpu_sample(cpus: list[int] | None = None, proc: str | os.PathLike = "/proc") -> CpuSample | None:
    """The counters now, on ``cpus`` (default: :func:`allowed_cpus`); None where ``/proc`` cannot be read."""
    cpus = allowed_cpus() if cpus is None else cpus
    tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
    try:
        stat = Path(proc, "stat").read_text().splitlines()
        own = Path(proc, "self", "stat").read_text()
    except OSError:
        return None
    wanted = {f"cpu{c}" for c in cpus}
    busy = 0
    seen = 0
    for line in stat:
        parts = line.split()
        if parts and parts[0] in wanted:
            # user nice system idle iowait irq softirq steal ...: all but idle and iowait is busy
            # (steal: the hypervisor gave the core to someone else); guest time is inside user
            v = [int(x) for x in parts[1:9]]
            busy += sum(v) - v[3] - v[4]
            seen += 1
    if not seen:
        return None
    # with the reaped children (cutime, cstime: the DataLoader workers of past epochs) and the live ones
    mine = _ticks(own, children=True) + sum(_child_ticks(proc, pid) for pid in _children(proc))
    return CpuSample(time.monotonic(), busy / tick, mine / tick, seen)


def _ticks(stat: str, children: bool = False) -> int:
    """utime + stime (fields 14, 15 of ``/proc/<pid>/stat``; the fields after the command name start at
    field 3), with cutime + cstime (16, 17) if ``children``."""
    rest = stat.rsplit(")", 1)[1].split()
    return sum(int(x) for x in rest[11 : 15 if children else 13])


def _children(proc: str | os.PathLike) -> list[int]:
    """The live child processes of this one (DataLoader workers), from ``/proc/self/task/*/children``."""
    pids: list[int] = []
    try:
        for task in Path(proc, "self", "task").iterdir():
            pids += [int(p) for p in (task / "children").read_text().split()]
    except OSError:
        return []
    return pids


def _child_ticks(proc: str | os.PathLike, pid: int) -> int:
    try:
        return _ticks(Path(proc, str(pid), "stat").read_text())
    except (OSError, IndexError, ValueError):  # it ended meanwhile (then it is in cutime next time)
        return 0


def others_busy_cores(a: CpuSample, b: CpuSample) -> float:
    """Cores other processes kept busy between ``a`` and ``b`` (0 or more)."""
    dt = b.time - a.time
    if dt <= 0:
        return 0.0
    return max(0.0, ((b.busy - a.busy) - (b.own - a.own)) / dt)


def threads_for(cores: int, others: float, margin: float = MARGIN) -> int:
    """Threads for ``cores`` cores of which others keep ``others`` busy: the free ones, at least 1
    (others up to ``margin`` take nothing; each further core, started by more than ``margin``, takes one)."""
    return max(1, min(cores, cores - math.ceil(others - margin)))


def choose_threads(
    window_s: float = 0.25,
    sample=cpu_sample,  # noqa: ANN001 - () -> CpuSample | None
) -> tuple[int, float | None]:
    """(threads, cores busy with others) measured over ``window_s`` seconds now; (cores, None) where
    ``/proc`` cannot be read."""
    a = sample()
    if a is None:
        return len(allowed_cpus()), None
    time.sleep(window_s)
    b = sample()
    if b is None:
        return a.cores, None
    others = others_busy_cores(a, b)
    return threads_for(b.cores, others), others


def apply_threads(spec: int | str | None) -> int:
    """Set torch's intra-op thread count from the ``threads`` config key: None keeps torch's default (one
    per core), an int fixes it, ``auto`` chooses it (:func:`choose_threads`). Returns the count in use."""
    if spec is None:
        return torch.get_num_threads()
    if str(spec).lower() == "auto":
        n, others = choose_threads()
        log.info(
            "threads=auto: %s of %d cores busy with other processes: %d intra-op thread%s",
            "?" if others is None else f"{others:.2f}",
            len(allowed_cpus()),
            n,
            "s" if n > 1 else "",
        )
        torch.set_num_threads(n)
        return n
    n = int(spec)
    if n < 1:
        raise ValueError(f"threads must be >= 1, auto or null, got {spec}")
    torch.set_num_threads(n)
    return n


class AdaptiveThreads(L.Callback):
    """``threads: auto`` during training: every ``every_n_batches`` training batches, the cores other
    processes kept busy since the last look decide the intra-op thread count (:func:`threads_for`).
    Measured over the batches themselves, it costs two reads of ``/proc`` and no pause.

    Args:
        every_n_batches: batches between decisions.
        sample: the counter reader (tests inject one).
    """

    def __init__(self, every_n_batches: int = 20, sample=cpu_sample) -> None:  # noqa: ANN001
        if int(every_n_batches) < 1:
            raise ValueError(f"every_n_batches must be >= 1, got {every_n_batches}")
        self.every_n_batches = int(every_n_batches)
        self.sample = sample
        self._last: CpuSample | None = None
        self._batches = 0
        self.changes: list[tuple[int, float, int]] = []  # (global step, others, threads) at each change

    def _look(self, step: int) -> None:
        now = self.sample()
        if now is None:
            return
        if self._last is not None:
            others = others_busy_cores(self._last, now)
            n, current = threads_for(now.cores, others), torch.get_num_threads()
            if n != current:
                log.info(
                    "threads=auto: %.2f of %d cores busy with other processes: %d -> %d intra-op threads",
                    others,
                    now.cores,
                    current,
                    n,
                )
                torch.set_num_threads(n)
                self.changes.append((step, others, n))
        self._last = now
        self._batches = 0

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # validation and loader start-up since the last look are not training work: start a fresh window
        self._last = self.sample()
        self._batches = 0

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int
    ) -> None:  # noqa: ANN001
        self._batches += 1
        if self._batches >= self.every_n_batches:
            self._look(trainer.global_step)
