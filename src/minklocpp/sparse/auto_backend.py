"""``AutoBackend`` (``sparse_backend=auto``, the default): the fastest backend that works on this machine.

The candidates are the fused CPU kernels (:class:`FusedCpuBackend`, where they compile and pass a start-up
self-check against the torch backend) and the pure-PyTorch :class:`TorchBackend`; spconv is never chosen
implicitly. At every intra-op thread count the run uses (``torch.get_num_threads()``, which ``threads: auto``
may change during training) a short measurement of a few convolutions, forward and backward, picks the faster.
The measurement is cached per machine in ``~/.cache/minklocpp/sparse_backend.json`` (``$XDG_CACHE_HOME``
honoured), keyed by CPU model, kernel variant, torch version, thread count and the kernels' source hash; a
cached choice costs nothing. Each choice is logged once and kept in :attr:`AutoBackend.choices`
(:func:`backend_record` is what a run directory records of it, ``minklocpp.run_dir.RunDir.write_sparse_backend``).

CUDA tensors take the torch backend's code, as they do in ``FusedCpuBackend``; on a machine with CUDA nothing is
compiled or measured before the first convolution on CPU tensors. A checkpoint stores ``AutoBackend`` (the
backends hold no weights), so it loads, evaluates and exports anywhere: the machine that loads it chooses again.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import platform
import statistics
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch

from minklocpp.io import atomic_write_json
from minklocpp.sparse import fused_backend
from minklocpp.sparse.backends import SparseBackend, TorchBackend
from minklocpp.sparse.fused_backend import FusedCpuBackend
from minklocpp.sparse.nn import StridedConv3d, SubmanifoldConv3d, TransposedConv3d
from minklocpp.sparse.tensor import SparseTensor

log = logging.getLogger(__name__)

# the per-machine cache of the measurements (the run directory's record happens to share its name)
CACHE_FILE = "sparse_backend.json"
# relative tolerance of the self-check, against the largest magnitude of each compared tensor
SELF_CHECK_RTOL = 1e-4


def default_cache_file() -> Path:
    """``$XDG_CACHE_HOME/minklocpp/sparse_backend.json`` (``~/.cache`` where it is unset)."""
    root = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(root, "minklocpp", CACHE_FILE)


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _surface_voxels(clouds: int = 2, size: int = 48, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(M, 4) int32 coords of ``clouds`` rolling height fields of ``size`` x ``size`` voxels (a surface: about
    nine neighbours in a 3^3 window, as quantised LiDAR scans), (M, 1) float32 ones."""
    gen = torch.Generator().manual_seed(seed)
    xy = torch.stack(torch.meshgrid(torch.arange(size), torch.arange(size), indexing="ij"), -1).reshape(-1, 2)
    rows = []
    for b in range(clouds):
        phase = torch.rand(2, generator=gen) * 6.28
        z = (6 * torch.sin(xy[:, 0] / 7.0 + phase[0]) + 6 * torch.cos(xy[:, 1] / 9.0 + phase[1])).round().long()
        rows.append(torch.cat([torch.full((len(xy), 1), b), xy, z[:, None]], 1))
    coords = torch.cat(rows).int()
    return coords, torch.ones(coords.shape[0], 1)


class _Probe(torch.nn.Module):
    """Convolutions of the cloud branch's kinds (k3 submanifold, strided, transposed; 32 and 64 channels)."""

    def __init__(self, backend: SparseBackend) -> None:
        super().__init__()
        gen = torch.Generator().manual_seed(0)
        self.layers = torch.nn.ModuleList(
            [
                SubmanifoldConv3d(1, 32, 3, backend),
                SubmanifoldConv3d(32, 32, 3, backend),
                StridedConv3d(32, 64, backend),
                SubmanifoldConv3d(64, 64, 3, backend),
                TransposedConv3d(64, 32, backend),
            ]
        )
        for layer in self.layers:  # the same weights for every backend
            layer.weight.data = torch.randn(layer.weight.shape, generator=gen) / layer.weight.shape[1] ** 0.5

    def run(self, coords: torch.Tensor, feats: torch.Tensor) -> list[torch.Tensor]:
        """Forward + backward from fresh coordinates (maps built inside); [output, every weight gradient]."""
        self.zero_grad(set_to_none=True)
        y = SparseTensor.from_batch(coords, feats)
        for layer in self.layers:
            y = layer(y)
            y = y.replace_feats(torch.relu(y.F))
        (y.F * torch.linspace(-1, 1, y.F.numel()).view_as(y.F)).sum().backward()
        return [y.F.detach()] + [layer.weight.grad for layer in self.layers]


@contextlib.contextmanager
def _probing() -> Iterator[None]:
    """Where the probe runs: with autograd (also inside validation's inference mode or no_grad), without
    autocast, and on a copy of the global random stream (the layers' default initialisation draws from it:
    the run's own draws stay as they were)."""
    with (
        torch.random.fork_rng(devices=[]),
        torch.inference_mode(False),
        torch.enable_grad(),
        torch.autocast("cpu", enabled=False),
    ):
        yield


def self_check(backend: SparseBackend, reference: SparseBackend | None = None) -> str | None:
    """None when ``backend`` computes the probe's output and weight gradients as ``reference`` (the torch
    backend) does, within SELF_CHECK_RTOL of each tensor's largest magnitude; else what differs."""
    coords, feats = _surface_voxels(clouds=1, size=24, seed=1)
    with _probing():
        got = _Probe(backend).run(coords, feats)
        want = _Probe(reference or TorchBackend()).run(coords, feats)
    names = ["output"] + [f"weight gradient {i}" for i in range(len(got) - 1)]
    for name, a, b in zip(names, got, want):
        scale = float(b.abs().max()) or 1.0
        err = float((a - b).abs().max()) if a.shape == b.shape else float("inf")
        if not err <= SELF_CHECK_RTOL * scale:
            return f"{name} differs from the torch backend's by {err:.3g} (largest magnitude {scale:.3g})"
    return None


def measure(backends: dict[str, SparseBackend], rounds: int = 5, budget_s: float = 3.0) -> dict[str, float]:
    """Median ms of the probe's forward + backward per backend at the current thread count, in interleaved
    rounds after one warm-up each. A backend slower than twice the fastest after a round is not timed further,
    and no round starts after ``budget_s`` seconds once each backend has two."""
    coords, feats = _surface_voxels()
    times: dict[str, list[float]] = {name: [] for name in backends}
    start_all = time.perf_counter()
    with _probing():
        probes = {name: _Probe(b) for name, b in backends.items()}
        for r in range(rounds + 1):
            for name, probe in probes.items():
                if r > 1 and statistics.median(times[name]) > 2 * min(statistics.median(t) for t in times.values()):
                    continue
                start = time.perf_counter()
                probe.run(coords, feats)
                if r:
                    times[name].append(1e3 * (time.perf_counter() - start))
            if r >= 2 and time.perf_counter() - start_all > budget_s:
                break
    return {name: round(statistics.median(t), 3) for name, t in times.items()}


_fused_checks: dict[str | None, tuple[FusedCpuBackend | None, str | None]] = {}  # per forced variant, per process


def _checked_fused() -> tuple[FusedCpuBackend | None, str | None]:
    """``(backend, None)`` where the fused kernels build and pass :func:`self_check`, else ``(None, why not)``;
    once per process (and ``MINKLOCPP_FUSED_ISA``)."""
    variant = os.environ.get(fused_backend.ISA_ENV)
    if variant not in _fused_checks:
        fused: FusedCpuBackend | None = None
        try:
            fused_backend.kernels()
            fused = FusedCpuBackend()
            problem = self_check(fused) if fused.isa is not None else "no kernel variant runs on this CPU"
        except (RuntimeError, ValueError) as error:  # no compiler, no AVX2 / AVX-512, a bad MINKLOCPP_FUSED_ISA
            problem = str(error)
        if problem is not None:
            fused = None
            log.warning("sparse_backend=auto: the fused CPU kernels are left out (%s)", problem)
        _fused_checks[variant] = (fused, problem)
    return _fused_checks[variant]


class AutoBackend(SparseBackend):
    """The faster of the fused CPU kernels and the torch backend at each thread count (see the module).

    Args:
        cache_file: the measurements' cache (None: :func:`default_cache_file`; ``""``: none, measure every time).
    """

    def __init__(self, cache_file: str | None = None) -> None:
        self.cache_file = default_cache_file() if cache_file is None else (Path(cache_file) if cache_file else None)
        self.torch = TorchBackend()
        self.fused: FusedCpuBackend | None = None
        self.fused_problem: str | None = None  # why the fused kernels are not a candidate
        self._checked = False
        self.choices: dict[int, dict[str, Any]] = {}  # threads -> {"backend", "ms", "source"}
        self._chosen: dict[int, SparseBackend] = {}
        if not torch.cuda.is_available():
            self.backend_for(torch.get_num_threads())

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def _candidates(self) -> dict[str, SparseBackend]:
        if not self._checked:
            self._checked = True
            self.fused, self.fused_problem = _checked_fused()
        found: dict[str, SparseBackend] = {"torch": self.torch}
        if self.fused is not None:
            found["fused_cpu"] = self.fused
        return found

    def _cache_key(self, threads: int) -> str:
        isa = self.fused.isa if self.fused is not None else "none"
        source = fused_backend.source_hash() if self.fused is not None else "-"
        return f"{cpu_model()} | fused {isa} | torch {torch.__version__} | {threads} threads | kernels {source}"

    def _read_cache(self) -> dict:
        if self.cache_file is None or not self.cache_file.is_file():
            return {}
        try:
            data = json.loads(self.cache_file.read_text())
            return data if isinstance(data, dict) else {}
        except (OSError, ValueError) as error:
            log.warning("sparse_backend=auto: ignoring the unreadable cache %s (%s)", self.cache_file, error)
            return {}

    def _write_cache(self, key: str, entry: dict) -> None:
        if self.cache_file is None:
            return
        try:
            data = self._read_cache()
            data[key] = entry
            atomic_write_json(self.cache_file, data)
        except OSError as error:
            log.warning("sparse_backend=auto: cannot write the cache %s (%s)", self.cache_file, error)

    def backend_for(self, threads: int) -> SparseBackend:
        """The backend CPU convolutions run at ``threads`` intra-op threads (chosen on first use)."""
        chosen = self._chosen.get(threads)
        if chosen is not None:
            return chosen
        candidates = self._candidates()
        if len(candidates) == 1:
            name, ms, source = "torch", {}, "the only candidate"
        else:
            key = self._cache_key(threads)
            entry = self._read_cache().get(key)
            if isinstance(entry, dict) and entry.get("backend") in candidates:
                name, ms, source = entry["backend"], entry.get("ms", {}), f"cached in {self.cache_file}"
            else:
                previous = torch.get_num_threads()
                torch.set_num_threads(threads)
                try:
                    ms = measure(candidates)
                finally:
                    torch.set_num_threads(previous)
                name = min(ms, key=ms.get)
                source = "measured now"
                self._write_cache(key, {"backend": name, "ms": ms, "measured": time.strftime("%Y-%m-%dT%H:%M:%S")})
        backend = candidates[name]
        label = f"{name} ({self.fused.isa})" if name == "fused_cpu" and self.fused is not None else name
        timing = ", ".join(f"{k} {v:.1f} ms" for k, v in ms.items())
        log.info(
            "sparse_backend=auto: %s at %d thread%s (%s%s)",
            label,
            threads,
            "s" if threads > 1 else "",
            source,
            f"; probe {timing}" if timing else "",
        )
        self.choices[threads] = {
            "backend": name,
            "isa": self.fused.isa if name == "fused_cpu" else None,
            "ms": ms,
            "source": source,
        }
        self._chosen[threads] = backend
        return backend

    def _pick(self, x: SparseTensor) -> SparseBackend:
        if x.F.device.type != "cpu":
            return self.torch
        return self.backend_for(torch.get_num_threads())

    def submanifold_conv(self, x: SparseTensor, weight: torch.Tensor, kernel_size: int) -> SparseTensor:
        return self._pick(x).submanifold_conv(x, weight, kernel_size)

    def strided_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        return self._pick(x).strided_conv(x, weight)

    def transposed_conv(self, x: SparseTensor, weight: torch.Tensor) -> SparseTensor:
        return self._pick(x).transposed_conv(x, weight)


def backend_record(net: torch.nn.Module) -> dict[str, Any]:
    """What ran the sparse convolutions of ``net``: the configured backend(s) and, for ``AutoBackend``, its choice
    at every thread count so far."""
    configured: dict[str, SparseBackend] = {}
    for module in net.modules():
        backend = getattr(module, "backend", None)
        if isinstance(backend, SparseBackend):
            configured.setdefault(repr(backend), backend)
    record: dict[str, Any] = {"configured": sorted(configured)}
    for backend in configured.values():
        if isinstance(backend, AutoBackend):
            record["auto"] = {str(n): c for n, c in sorted(backend.choices.items())}
            if backend.fused_problem:
                record["fused_cpu_left_out"] = backend.fused_problem
        elif isinstance(backend, FusedCpuBackend):
            record["fused_cpu_isa"] = backend.isa
    return record
