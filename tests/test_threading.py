"""Thread settings: the suite leaves OpenMP's wait policy to the user; ``threads: auto`` (the default) uses
the cores other processes leave free, measured from /proc without counting this process or its DataLoader
workers, at start and during training; and descriptors do not depend on the thread count beyond fp32
reordering."""

from __future__ import annotations

import copy
import os
import subprocess
import sys
from collections.abc import Callable
from typing import TypeVar

import numpy as np
import torch

from minklocpp.data.datasets import quantize
from minklocpp.models.cloud import MinkFPN
from minklocpp.models.encoders import CloudEncoder
from minklocpp.models.pooling import GeM
from minklocpp.tasks.export import surface_cloud

T = TypeVar("T")


def at_thread_counts(fn: Callable[[], T], counts: tuple[int, ...]) -> list[T]:
    """``fn()`` run once at each intra-op thread count, in order; torch's count restored after."""
    previous = torch.get_num_threads()
    try:
        out = []
        for threads in counts:
            torch.set_num_threads(threads)
            out.append(fn())
        return out
    finally:
        torch.set_num_threads(previous)


def _policy(env: dict) -> str:
    code = "import minklocpp, os; print(os.environ.get('OMP_WAIT_POLICY', 'unset'))"
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
    ).stdout.strip()


def test_importing_the_suite_leaves_the_wait_policy_to_the_user() -> None:
    """Passive waiting costs ~3x on an idle machine (src/minklocpp/__init__.py): the suite never sets it; a
    busy core is met with fewer threads instead (threads=auto, below)."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    assert _policy(env) == "unset"
    assert _policy({**env, "OMP_WAIT_POLICY": "PASSIVE"}) == "PASSIVE"


def test_cloud_descriptors_do_not_depend_on_the_thread_count() -> None:
    coords = []
    for i in range(4):
        v = quantize(surface_cloud(4096, i), 0.01)
        coords.append(np.c_[np.full((v.shape[0], 1), i, np.int32), v])
    coords = torch.from_numpy(np.concatenate(coords))
    feats = torch.ones(coords.shape[0], 1)
    torch.manual_seed(0)
    net = CloudEncoder(MinkFPN(out_channels=64), GeM(), 64).train()

    def descriptors_and_gradient() -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            d = net(coords, feats, 4)
        net64 = copy.deepcopy(net).double()  # gradients of a batch-norm net are ill-conditioned in fp32
        net64(coords, feats.double(), 4).square().sum().backward()
        return d, net64.backbone.conv0.weight.grad

    (d1, g1), (d2, g2) = at_thread_counts(descriptors_and_gradient, (1, 2))
    # fp32 sums in another order (batch-norm statistics over ~16k voxels): ~1e-5 relative; a race
    # (spconv's with 2 threads) gives O(1) errors
    assert float((d1 - d2).abs().max()) <= 1e-4 * float(d1.abs().max())
    assert float((g1 - g2).abs().max()) <= 1e-9 * float(g1.abs().max())


# ---------------------------------------------------------------- threads=auto


def test_threads_for_the_free_cores() -> None:
    from minklocpp.training.threads import threads_for

    table = {
        (2, 0.0): 2,
        (2, 0.2): 2,
        (2, 0.3): 1,
        (2, 1.0): 1,
        (2, 1.3): 1,
        (2, 3.0): 1,
        (1, 0.0): 1,
        (4, 1.0): 3,
        (4, 1.3): 2,
        (16, 0.26): 15,
        (16, 0.0): 16,
    }
    assert {k: threads_for(*k) for k in table} == table


def _fake_proc(  # noqa: ANN202
    root,  # noqa: ANN001
    cpus: dict[int, list[int]],
    own: list[int],
    children: dict[int, list[int]],
):
    """A /proc with ``cpuN`` lines (user nice system idle iowait irq softirq steal), this process's
    utime stime cutime cstime, and live children with their utime stime."""
    total = [sum(v[i] for v in cpus.values()) for i in range(8)]
    lines = ["cpu " + " ".join(map(str, total + [0, 0]))] + [
        f"cpu{c} " + " ".join(map(str, v + [0, 0])) for c, v in cpus.items()
    ]
    (root / "stat").write_text("\n".join(lines + ["intr 1 2 3", "ctxt 4"]) + "\n")

    def pid_stat(name: str, ticks: list[int]) -> str:  # fields 1-13, then utime stime cutime cstime, then more
        return (
            f"42 ({name}) R "
            + " ".join(["1"] * 10)
            + " "
            + " ".join(map(str, ticks + [0] * (4 - len(ticks))))
            + " 20 0 1 0"
        )

    (root / "self" / "task" / "42").mkdir(parents=True, exist_ok=True)
    (root / "self" / "stat").write_text(pid_stat("python) (x", own))  # a command name with ") (" in it
    (root / "self" / "task" / "42" / "children").write_text(" ".join(map(str, children)) + " 999")  # 999: ended
    for pid, ticks in children.items():
        (root / str(pid)).mkdir(exist_ok=True)
        (root / str(pid) / "stat").write_text(pid_stat("pt_data_worker", ticks))


def test_cpu_sample_counts_this_process_and_its_workers_as_own(tmp_path) -> None:
    import minklocpp.training.threads as th

    tick = os.sysconf("SC_CLK_TCK")
    # cpu0, cpu1 are ours; cpu2 (busy, another cgroup's) is not
    _fake_proc(
        tmp_path,
        {0: [100, 0, 50, 400, 10, 0, 0, 5], 1: [300, 5, 40, 100, 0, 3, 2, 0], 2: [999, 0, 0, 0, 0, 0, 0, 0]},
        own=[60, 20, 7, 3],
        children={77: [30, 10]},
    )
    a = th.cpu_sample([0, 1], tmp_path)
    assert a.cores == 2
    assert a.busy * tick == (100 + 50 + 5) + (300 + 5 + 40 + 3 + 2)  # idle and iowait are not busy; steal is
    assert a.own * tick == 60 + 20 + 7 + 3 + 30 + 10
    # 1 s later: others used one core (100 ticks), this process 40 ticks, its worker 20
    _fake_proc(
        tmp_path,
        {0: [160, 0, 50, 440, 10, 0, 0, 5], 1: [400, 5, 40, 100, 0, 3, 2, 0], 2: [999, 0, 0, 0, 0, 0, 0, 0]},
        own=[100, 20, 7, 3],
        children={77: [50, 10]},
    )
    b = th.cpu_sample([0, 1], tmp_path)
    b = th.CpuSample(a.time + 1.0, b.busy, b.own, b.cores)
    assert abs(th.others_busy_cores(a, b) - (160 - 60) / tick) < 1e-9
    assert th.cpu_sample([5], tmp_path) is None  # no such cpu
    assert th.cpu_sample([0], tmp_path / "missing") is None


def test_cpu_sample_of_this_machine_sees_a_busy_child_as_own() -> None:
    """A spinning child (as a DataLoader worker) is this process's own work, not another process's."""
    import time

    from minklocpp.training.threads import cpu_sample

    a = cpu_sample()
    if a is None:
        import pytest

        pytest.skip("no /proc")
    child = subprocess.Popen([sys.executable, "-c", "import time\nt = time.time()\nwhile time.time() - t < 5: pass"])
    try:
        time.sleep(0.8)
        b = cpu_sample()
    finally:
        child.kill()
        child.wait()
    assert b.own - a.own >= 0.1  # the child's CPU time (it gets at least a fraction of a core on a loaded machine)
    assert b.busy - a.busy >= b.own - a.own - 0.05  # the cores were busy at least with our own work (tick granularity)


def test_adaptive_threads_follow_the_free_cores(monkeypatch) -> None:
    from types import SimpleNamespace

    from minklocpp.training.threads import AdaptiveThreads, CpuSample

    # others keep 0, then 1.0, then 0.1 cores busy (2 cores), each window 10 s
    busy, samples = [0.0], []
    for others in (0.0, 1.0, 1.0, 0.1):
        samples.append(CpuSample(10.0 * len(samples), busy[0], 0.0, 2))
        busy[0] += 10.0 * others
    samples.append(CpuSample(10.0 * len(samples), busy[0], 0.0, 2))
    it = iter(samples)
    cb = AdaptiveThreads(every_n_batches=3, sample=lambda: next(it))
    trainer = SimpleNamespace(global_step=0)
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    seen = []
    try:
        cb.on_train_epoch_start(trainer, None)
        for step in range(12):
            trainer.global_step = step
            cb.on_train_batch_end(trainer, None, None, None, step)
            seen.append(torch.get_num_threads())
    finally:
        torch.set_num_threads(previous)
    # decisions after batches 3, 6, 9, 12: 2 (idle), 1 (a core busy), 1, 2 (free again)
    assert seen == [2] * 5 + [1] * 6 + [2]
    assert [n for _, _, n in cb.changes] == [1, 2]


def test_apply_threads_and_the_training_callback(monkeypatch) -> None:
    from omegaconf import OmegaConf

    import minklocpp.training.threads as th
    from minklocpp.tasks.common import build_callbacks

    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        assert th.apply_threads(None) == 2 and torch.get_num_threads() == 2  # null: torch's default, untouched
        assert th.apply_threads(1) == 1 and torch.get_num_threads() == 1
        monkeypatch.setattr(th, "choose_threads", lambda: (3, 0.5))
        assert th.apply_threads("auto") == 3 and torch.get_num_threads() == 3
        import pytest

        with pytest.raises(ValueError, match="threads"):
            th.apply_threads(0)
    finally:
        torch.set_num_threads(previous)
    kinds = {
        spec: [type(c).__name__ for c in build_callbacks(OmegaConf.create({"threads": spec, "callbacks": {}}))]
        for spec in ("auto", 1, None)
    }
    assert kinds == {"auto": ["AdaptiveThreads"], 1: [], None: []}


def test_image_descriptors_do_not_depend_on_the_thread_count() -> None:
    from minklocpp.models.encoders import ImageEncoder

    torch.manual_seed(0)
    net = ImageEncoder(GeM(), 64).eval()
    images = torch.randn(4, 3, 48, 64)
    with torch.no_grad():
        d1, d2 = at_thread_counts(lambda: net(images), (1, 2))
    assert float((d1 - d2).abs().max()) <= 1e-5 * float(d1.abs().max())


def test_a_training_run_with_threads_auto(tiny_pnv, tmp_path) -> None:
    """The default threads=auto through the entry script: the count is chosen (and logged) at start, and
    the run, with the AdaptiveThreads callback among its callbacks, completes."""
    from tinyrun import run_script, tiny_overrides

    overrides = [o for o in tiny_overrides(tiny_pnv, tmp_path, tmp_path / "run") if o != "threads=1"]
    proc = run_script("train.py", overrides + ["trainer.max_epochs=1", "test=false"], extra_env={"OMP_NUM_THREADS": ""})
    assert proc.returncode == 0, proc.stderr[-3000:]
    log = proc.stdout + proc.stderr
    assert "threads=auto:" in log and "intra-op thread" in log
