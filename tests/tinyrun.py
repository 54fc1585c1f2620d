"""Running the entry scripts on the tiny hand-made dataset of ``conftest.write_tiny_pnv``."""

from __future__ import annotations

import contextlib
import fcntl
import importlib.util
import io
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import lightning as L

from tinydata import REPO, TEST_REGIONS, VAL_REGIONS


def session_root(factory) -> Path:  # noqa: ANN001 (pytest.TempPathFactory)
    """The temporary folder of the whole test session: with pytest-xdist, the parent of the workers' own
    (``popen-gw0``, ...), which every worker of one ``pytest -n`` run shares."""
    base = factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def once(root: Path, name: str, build: Callable[[Path], None]) -> Path:
    """``root / name``, made by ``build(root / name)`` once per test session although several pytest-xdist workers
    ask for it: the first builds it under a file lock, the others wait for it, then everybody reads it (copy it
    to change it). A build that failed (its exception fails the asking test) is removed and redone by the next."""
    folder, done = root / name, root / f".{name}.done"
    with open(root / f".{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes, or when the worker dies
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            build(folder)
            done.touch()
    return folder


def save_process(proc: subprocess.CompletedProcess, path: Path) -> None:
    """``proc`` as JSON, for the workers that did not run it (``load_process``)."""
    path.write_text(
        json.dumps(
            {
                "args": [str(a) for a in proc.args],
                "returncode": proc.returncode,
                "stdout": proc.stdout,
                "stderr": proc.stderr,
            }
        )
    )


def load_process(path: Path) -> subprocess.CompletedProcess:
    d = json.loads(path.read_text())
    return subprocess.CompletedProcess(d["args"], d["returncode"], d["stdout"], d["stderr"])


def tiny_overrides(info: dict, tmp: Path, run_dir: Path | None = None, data_only: bool = False) -> list[str]:
    """Overrides that point ``data=oxford`` at the tiny dataset with small, fast settings
    (``data_only``: just the data and paths keys, for prepare.py / validate.py)."""
    prep = tmp / "prepared"
    out = [
        "data=oxford",
        f"data.root={info['root']}",
        f"data.image_root={info['image_root']}",
        f"data.prepared_dir={prep}",
        f"data.benchmark.index_path={prep}/lidar2image_ndx.pickle",
        "data.benchmark.drop_last_train_run=false",
        "data.benchmark.eval_runs=null",
        f"data.benchmark.test_regions={TEST_REGIONS}".replace(" ", ""),
        f"data.benchmark.val_regions={VAL_REGIONS}".replace(" ", ""),
        f"data.loader.num_points={info['num_points']}",
        "data.loader.max_points=null",
        "data.loader.val_batch_size=8",
        "data.loader.eval_batch_size=8",
        "data.loader.quantization_step=0.05",
        "trainer.enable_progress_bar=false",
        "trainer.enable_model_summary=false",
        "trainer.log_every_n_steps=1",
        f"paths.log_dir={tmp / 'logs'}",
        f"paths.data_dir={tmp / 'data'}",
        "threads=1",
    ]
    if data_only:
        out = [o for o in out if o.startswith(("data", "paths"))]
    if run_dir is not None:
        out.append(f"hydra.run.dir={run_dir}")
    return out


def run_script(
    script: str, overrides: list[str], timeout: float = 600, extra_env: dict | None = None
) -> subprocess.CompletedProcess:
    """Run ``src/<script>`` with Hydra overrides; the tests directory is importable (test-only callbacks)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "tests"), env.get("PYTHONPATH", "")])
    env.setdefault("OMP_NUM_THREADS", "1")
    env.update(extra_env or {})
    return subprocess.run(
        [sys.executable, str(REPO / "src" / script), *overrides],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=REPO,
    )


_scripts: dict[str, ModuleType] = {}


def run_main(script: str, argv: list[str]) -> subprocess.CompletedProcess:
    """Run the argparse entry script ``src/<script>`` in this process through its ``main(argv)`` (no Python start,
    no torch import: ~10 s less than ``run_script``), from the repository root as ``run_script`` does; its exit
    code (``argparse`` errors included) and printed output come back as a ``CompletedProcess``. For tests that
    check only the exit code and the messages; each script keeps one ``run_script`` test of its real command line."""
    main = _entry(script).main
    out, err, here, saved_argv = io.StringIO(), io.StringIO(), Path.cwd(), list(sys.argv)
    os.chdir(REPO)
    sys.argv = [str(REPO / "src" / script), *argv]  # argparse's prog: the script's name, as on the command line
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(list(argv))
            except SystemExit as e:  # argparse's usage errors, sys.exit(...)
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
                if not isinstance(e.code, (int, type(None))):
                    print(e.code, file=sys.stderr)
    finally:
        os.chdir(here)
        sys.argv = saved_argv
    return subprocess.CompletedProcess([script, *argv], int(code or 0), out.getvalue(), err.getvalue())


def _entry(script: str) -> ModuleType:
    """``src/<script>`` imported once per session (not as ``__main__``)."""
    if script not in _scripts:
        spec = importlib.util.spec_from_file_location(f"_entry_{Path(script).stem}", REPO / "src" / script)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        task = module.main
        while hasattr(task, "__wrapped__"):
            task = task.__wrapped__
        task.__module__ = "__main__"  # Hydra finds ../conf and names the job from the script's file, as when run
        _scripts[script] = module
    return _scripts[script]


def run_hydra_main(script: str, overrides: list[str]) -> subprocess.CompletedProcess:
    """Run the Hydra entry script ``src/<script>`` in this process (its ``@hydra.main`` with ``overrides`` as the
    command line): the exit code and what it printed (Hydra's console log and the last line of ``clear_errors``)
    as a ``CompletedProcess``, as ``run_script`` gives them, ~8 CPU s sooner (no Python start, no imports).
    The process state a task sets (logging, torch's thread count and deterministic mode, environment, working
    directory, Hydra's global state) is put back afterwards. For refusals, and for runs whose command line has
    its own ``run_script`` test; a run that is killed, or whose callback patches torch or the process, keeps
    ``run_script``."""
    import logging

    import torch
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig

    main = _entry(script).main
    root = logging.getLogger()
    saved_loggers = {
        name: (lg.level, list(lg.handlers), lg.propagate, lg.disabled)
        for name, lg in logging.Logger.manager.loggerDict.items()
        if isinstance(lg, logging.Logger)
    }
    saved_root = (root.level, list(root.handlers))
    saved_env, saved_argv, threads, here = dict(os.environ), list(sys.argv), torch.get_num_threads(), Path.cwd()
    deterministic = (
        torch.are_deterministic_algorithms_enabled(),
        torch.is_deterministic_algorithms_warn_only_enabled(),
    )
    cudnn = (torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark)
    saved_hydra_config = HydraConfig.instance().cfg
    out, err = io.StringIO(), io.StringIO()
    os.chdir(REPO)
    sys.argv = [str(REPO / "src" / script), *overrides]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                main()
                code = 0
            except SystemExit as e:
                code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        sys.argv = saved_argv
        os.chdir(here)
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(
            deterministic[0], warn_only=deterministic[1]
        )  # trainer.deterministic=true sets it
        torch.backends.cudnn.deterministic, torch.backends.cudnn.benchmark = cudnn
        os.environ.clear()
        os.environ.update(saved_env)
        GlobalHydra.instance().clear()
        HydraConfig.instance().cfg = saved_hydra_config
        for handler in root.handlers:
            if handler not in saved_root[1]:
                handler.close()
        root.setLevel(saved_root[0])
        root.handlers[:] = saved_root[1]
        for name, (level, handlers, propagate, disabled) in saved_loggers.items():
            lg = logging.getLogger(name)
            lg.setLevel(level)
            lg.handlers[:] = handlers
            lg.propagate, lg.disabled = propagate, disabled
    return subprocess.CompletedProcess([script, *overrides], int(code or 0), out.getvalue(), err.getvalue())


class KillAfterEpoch(L.Callback):
    """Test only: SIGKILL this process during the epoch after ``epoch`` (after its first batch), i.e.
    once epoch ``epoch`` and its checkpoints are complete and some later work is lost. A resumed fit (the
    run keeps its config, this callback included) is not killed."""

    def __init__(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def on_train_batch_end(
        self, trainer: L.Trainer, pl_module: L.LightningModule, outputs, batch, batch_idx: int
    ) -> None:  # noqa: ANN001
        if trainer.current_epoch == self.epoch + 1 and batch_idx == 0 and trainer.ckpt_path is None:
            import signal

            os.kill(os.getpid(), signal.SIGKILL)
