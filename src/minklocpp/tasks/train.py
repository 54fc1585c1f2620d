"""Train, then test the best checkpoint (validation-selected)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from minklocpp.tasks.config_checks import check_train_config
from minklocpp.tasks.resume import Resume, check_weights_fit, prepare_resume
from minklocpp.tasks.launch import Launch
from minklocpp.tasks.run_log import follow_run_log
from minklocpp.reporting.report import floor_table
from minklocpp.run_dir import RunDir
from minklocpp.sparse.auto_backend import backend_record
from minklocpp.tasks.common import (
    build_callbacks,
    build_datamodule,
    build_logger,
    build_module,
    results_table,
    setup_runtime,
)
from minklocpp.training.checkpoint_guard import CheckpointGuard, SafeCheckpointIO, checkpoint_dirs, probe_writable

log = logging.getLogger(__name__)


def train(cfg: DictConfig) -> float | None:
    """Fit and test; returns ``cfg.optimized_metric`` (for sweeps), or None if it was not logged.

    With ``ckpt_path`` the run continues with its own saved config (:mod:`minklocpp.tasks.resume`). Every
    refusal (a run directory that holds a run or is in use, a finished run, a changed config on resume) is
    decided before anything is written (:mod:`minklocpp.tasks.launch`)."""
    launch = Launch.start(cfg)
    resume = None
    if cfg.get("ckpt_path"):
        resume = prepare_resume(cfg)
        cfg = resume.cfg
    out = Path(cfg.paths.output_dir)
    run = RunDir(out)
    # DDP's child processes share the directory of rank zero, which checks it and holds the claim
    rank_zero = trainer_is_rank_zero()
    # a resume launched with hydra.run.dir=<the run> writes nothing of the launch into the run
    into_run = resume is not None and launch.run_dir is not None and launch.run_dir.resolve() == resume.run_dir
    # the setting that chose the directory a new run writes (a sweep's job directory, paths.output_dir)
    same = launch.run_dir is None or out.absolute() == launch.run_dir.absolute()
    option = launch.option if same else "paths.output_dir"
    if rank_zero:
        run.check_claim()
        if resume is None:
            run.refuse_existing(option)
        if not into_run:
            if launch.run_dir is not None and resume is not None:
                RunDir(launch.run_dir).refuse_existing(launch.option)
            launch.check()
    # a resumed run's group choices were checked when it started
    check_train_config(cfg, overrides=[] if resume else None)
    lock = run.claim() if rank_zero else None
    try:
        if rank_zero and resume is None:
            run.refuse_existing(option)  # again, under the claim
        if rank_zero and not into_run:
            launch.record()
        else:  # nothing of this launch is written into the run, but its log lines are
            launch.claim()
        if resume is not None:
            log.info("resuming %s from %s with the run's config", resume.run_dir, resume.ckpt)
        return _fit_and_test(cfg, resume, out)
    finally:
        if lock is not None:
            lock.release()


def _fit_and_test(cfg: DictConfig, resume: Resume | None, out: Path) -> float | None:
    if resume is not None and trainer_is_rank_zero():
        # the resumed epochs belong in the run's own train.log, wherever this launch's directory is
        follow_run_log(resume.run_dir)
    setup_runtime(cfg)
    callbacks = build_callbacks(cfg) + [CheckpointGuard()]
    if not cfg.trainer.get("fast_dev_run"):
        for d in checkpoint_dirs(callbacks):
            probe_writable(d)
    datamodule = build_datamodule(cfg)
    module = build_module(cfg)
    if resume is not None:
        check_weights_fit(
            module.state_dict(), resume.checkpoint.get("state_dict", {}), resume.ckpt, list(resume.changes)
        )
        if trainer_is_rank_zero():
            resume.record()
    plugins = [SafeCheckpointIO()]
    if cfg.trainer.get("plugins"):
        plugins = list(hydra.utils.instantiate(cfg.trainer.plugins)) + plugins
    trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=build_logger(cfg), plugins=plugins)
    if trainer.logger:
        trainer.logger.log_hyperparams(_flat_hparams(cfg))
    trainer.fit(module, datamodule=datamodule, ckpt_path=str(resume.ckpt) if resume else None)
    if trainer.is_global_zero:  # which sparse-convolution backend ran (sparse_backend=auto chooses per machine)
        RunDir(out).write_sparse_backend(backend_record(module.net))

    value = trainer.callback_metrics.get(cfg.optimized_metric)
    value = float(value) if value is not None else None
    best = _best_checkpoint(trainer)
    if cfg.get("test"):
        if best:
            # results.json names the checkpoint relative to the run directory (which may move)
            module.checkpoint_path = os.path.relpath(best, out.resolve()) if _inside(best, out) else best
        trainer.test(module, datamodule=datamodule, ckpt_path=best or None)
        if not trainer.is_global_zero:
            return value
        print("\nTest set (" + datamodule.name + "), checkpoint: " + (best or "final weights"))
        print(results_table(module.last_results))
        print("\nAgainst the training-free baselines on the same test set:")
        print(floor_table(module.last_results, datamodule.name, datamodule.test_set, cfg.paths.log_dir))
        print(f"\nrun directory: {out.resolve()}\nTensorBoard:   tensorboard --logdir {out.resolve()}")
    if trainer.is_global_zero:
        RunDir(out).mark_finished(
            "test" if cfg.get("test") else "fit",
            os.path.relpath(best, out.resolve()) if best and _inside(best, out) else best,
        )
    return value


def trainer_is_rank_zero() -> bool:
    """True outside DDP child processes (Lightning sets LOCAL_RANK / NODE_RANK in the processes it launches)."""
    return os.environ.get("LOCAL_RANK", "0") == "0" and os.environ.get("NODE_RANK", "0") == "0"


def _inside(path: str, directory: Path) -> bool:
    real, base = os.path.realpath(path), os.path.realpath(directory)
    return real.startswith(base + os.sep)


def _best_checkpoint(trainer) -> str:  # noqa: ANN001 - a lightning.Trainer
    """The validation-selected checkpoint of the first ModelCheckpoint, found beside the checkpoints if
    the stored path is stale (a run directory moved between epochs)."""
    cb = trainer.checkpoint_callback
    best = cb.best_model_path if cb else ""
    if best and not Path(best).is_file() and cb.dirpath and (Path(cb.dirpath) / Path(best).name).is_file():
        best = str(Path(cb.dirpath) / Path(best).name)
    return best


def _flat_hparams(cfg: DictConfig) -> dict:
    """Hyperparameters worth comparing across runs, flattened for TensorBoard's HPARAMS tab."""
    full = OmegaConf.to_container(cfg, resolve=True)
    container = {k: full.get(k) for k in ("data", "model", "loss", "optimizer", "scheduler", "modality", "seed")}
    flat: dict = {}

    def walk(prefix: str, node: object) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        elif isinstance(node, (int, float, str, bool)) or node is None:
            flat[prefix] = node if node is not None else "null"
        else:
            flat[prefix] = str(node)

    walk("", container)
    return flat
