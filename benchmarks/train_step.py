"""The training loop against the model: (a) the model's own forward + loss + backward throughput on
pre-collated batches of the default preset (``preset=cpu``: 2048 points, voxel 0.02, 48x64 images,
multimodal, batch 16), and (b) the whole Lightning training step (data loading and collate in the
suite's data module, forward, loss and mining, backward, Adam step, logging, the suite's callbacks) at
the same batch size, side by side in one process: the two are timed in alternating rounds and the
medians compared, so load from other users of the machine hits both alike. Then a breakdown of where
the step's time goes (loading, collate and quantisation, kernel maps, forward, loss, backward,
optimiser, Lightning overhead). Prints one JSON object (with ``os.getloadavg()`` before and after).

    python benchmarks/train_step.py [--steps 12] [--rounds 3] [--override key=value ...]
    # without the element cache, with torch's default threads (the suite before them):
    python benchmarks/train_step.py --override data.loader.cache_mb=0 threads=null

The step's rounds run on the element cache the earlier rounds filled, as every epoch after the first does;
the breakdown gives the loading time without it too.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from contextlib import contextmanager
from pathlib import Path

import torch

from _suite import peak_rss_mb, prepared_suite, suite_config


class StepTimer:
    """A Lightning callback: the wall time between consecutive training-batch ends (the whole step
    as the trainer runs it: fetching the batch, the step, the hooks, logging)."""

    def __init__(self) -> None:
        import lightning as L

        class _Timer(L.Callback):
            def __init__(self, owner: "StepTimer") -> None:
                self.owner = owner

            def on_train_epoch_start(self, trainer, pl_module) -> None:  # noqa: ANN001
                self.owner.marks = [time.perf_counter()]
                self.owner.sizes = []

            def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:  # noqa: ANN001
                self.owner.marks.append(time.perf_counter())
                self.owner.sizes.append(batch.batch_size)

        self.callback = _Timer(self)
        self.marks: list[float] = []
        self.sizes: list[int] = []


@contextmanager
def timed(store: dict, key: str):  # noqa: ANN201
    t0 = time.perf_counter()
    try:
        yield
    finally:
        store[key] = store.get(key, 0.0) + time.perf_counter() - t0


@contextmanager
def kernel_map_timer(store: dict):  # noqa: ANN201
    """Accumulate the time spent building kernel maps (submanifold and strided) in ``store``."""
    from minklocpp.sparse import kernel_map as km

    orig_sub, orig_pool = km.build_submanifold_map, km.pool_coordinates

    def sub(*a, **k):  # noqa: ANN002, ANN003, ANN202
        with timed(store, "kernel_maps"):
            return orig_sub(*a, **k)

    def pool(*a, **k):  # noqa: ANN002, ANN003, ANN202
        with timed(store, "kernel_maps"):
            return orig_pool(*a, **k)

    km.build_submanifold_map, km.pool_coordinates = sub, pool
    try:
        yield
    finally:
        km.build_submanifold_map, km.pool_coordinates = orig_sub, orig_pool


def _trainer(cfg, steps: int, timer: StepTimer):  # noqa: ANN001, ANN202
    import hydra

    from minklocpp.tasks.common import build_callbacks, build_logger

    # the suite's own trainer, callbacks and logger; one epoch of ``steps`` batches, no validation
    # (the checkpoint callbacks act at the end of an epoch and need validation: left out)
    return hydra.utils.instantiate(
        cfg.trainer,
        callbacks=build_callbacks(cfg) + [timer.callback],
        logger=build_logger(cfg),
        max_epochs=1,
        limit_train_batches=steps,
        limit_val_batches=0,
        enable_progress_bar=False,
        enable_model_summary=False,
        enable_checkpointing=False,
    )


def measure(steps: int, rounds: int, batch: int, overrides: list[str]) -> dict:

    out_dir = Path("/tmp/minklocpp_bench_train_step")
    cfg = suite_config(
        "default",
        [
            f"data.loader.batch_size={batch}",
            "callbacks.checkpoint=null",
            "callbacks.last_checkpoint=null",
            "callbacks.batch_size=null",
            *overrides,
        ],
        output_dir=str(out_dir),
    )
    load_before = os.getloadavg()
    from minklocpp.training.threads import apply_threads

    apply_threads(cfg.get("threads") or None)  # as every task does (setup_runtime): auto by default
    threads_at_start = torch.get_num_threads()
    dm, module = prepared_suite(cfg)
    opt = module.configure_optimizers()
    opt = opt["optimizer"] if isinstance(opt, dict) else opt
    # pre-collated batches: the first ``steps`` of an epoch, as the trainer sees them
    it = iter(dm.train_dataloader())
    batches = [next(it) for _ in range(steps)]
    del it

    def model_round() -> float:
        """samples/s of forward + loss + backward on the pre-collated batches (the first is a warm-up)."""
        t = n = 0.0
        for i, b in enumerate(batches):
            t0 = time.perf_counter()
            module.net.zero_grad(set_to_none=True)
            module._loss(b).total.backward()
            if i:
                t += time.perf_counter() - t0
                n += b.batch_size
        return n / t

    timer = StepTimer()

    def step_round() -> tuple[float, float]:
        """samples/s of the Lightning training step (steady state: the first batch of the epoch is left
        out) and the time to the first batch end (epoch start: loader, workers, first batch)."""
        trainer = _trainer(cfg, steps, timer)
        trainer.fit(module, datamodule=dm)
        gaps = [b - a for a, b in zip(timer.marks[1:-1], timer.marks[2:])]
        return sum(timer.sizes[1:]) / sum(gaps), timer.marks[1] - timer.marks[0]

    model_sps, step_sps, first = [], [], []
    for _ in range(rounds):  # alternate A / B
        model_sps.append(model_round())
        s, f = step_round()
        step_sps.append(s)
        first.append(f)

    # breakdown, phase by phase, on the batches of the same sampler: loading the elements and collating
    # (quantisation, masks) are timed as the work they are, wherever the loader runs them
    phases: dict[str, float] = {}
    dm._epoch = lambda: 0  # the batches of the rounds (epoch 0; the last trainer has moved on)
    loader = dm.train_dataloader()
    ds, collate = loader.dataset, loader.collate_fn
    n = 0
    for i, idx in enumerate(loader.batch_sampler):
        if i >= steps:
            break
        with timed(phases, "load_elements"):
            samples = [ds[j] for j in idx]
        with timed(phases, "collate"):
            b = collate(samples)
        if i == 0:
            phases.clear()
            continue
        if ds.cache is not None:  # the same elements without the cache (a cold epoch, or cache_mb=0)
            ds.cache, cache = None, ds.cache
            with timed(phases, "load_elements_uncached"):
                [ds[j] for j in idx]
            ds.cache = cache
        n += b.batch_size
        with kernel_map_timer(phases), timed(phases, "forward"):
            out = module.net(b).as_dict()
        with timed(phases, "loss_and_mining"):
            loss = module.loss(out, b.positives_mask, b.negatives_mask)
        with timed(phases, "backward"):
            opt.zero_grad(set_to_none=True)
            loss.total.backward()
        with timed(phases, "optimizer"):
            opt.step()
    ms = {k: round(1000 * v / n, 2) for k, v in phases.items()}
    model, step = statistics.median(model_sps), statistics.median(step_sps)
    ms_step = 1000 / step
    compute = ms["forward"] + ms["loss_and_mining"] + ms["backward"] + ms["optimizer"]
    data = ms["load_elements"] + ms["collate"]
    return {
        "benchmark": "train_step",
        "overrides": overrides,
        "threads_config": str(cfg.get("threads")),
        "threads_at_start": threads_at_start,
        "threads_at_end": torch.get_num_threads(),
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "unset"),
        "num_workers": dm.num_workers,
        "batch": batch,
        "steps_per_round": steps,
        "rounds": rounds,
        "model_fwd_bwd_samples_per_s": round(model, 2),
        "train_step_samples_per_s": round(step, 2),
        "ratio_step_to_model": round(step / model, 3),
        # round 1 of the step fills the element cache (a first epoch); the later rounds run on a warm one, as
        # every later epoch of a run does (the median is the warm figure when rounds >= 3)
        "per_round": {"model": [round(x, 2) for x in model_sps], "step": [round(x, 2) for x in step_sps]},
        "element_cache_mb": round(dm.element_cache.bytes / 2**20, 1) if dm.element_cache is not None else None,
        "epoch_start_s": round(statistics.median(first), 3),
        "batches_per_epoch": len(dm.train_dataloader().batch_sampler),
        "breakdown_ms_per_sample": {
            "train_step (Lightning, measured)": round(ms_step, 2),
            "load_elements (files, point subset, augmentation, image transform)": ms["load_elements"],
            "  the same without the element cache (epoch 0, or cache_mb=0)": ms.get(
                "load_elements_uncached", ms["load_elements"]
            ),
            "collate (quantisation, masks)": ms["collate"],
            "forward (incl. kernel maps)": ms["forward"],
            "  of which kernel maps": ms.get("kernel_maps", 0.0),
            "loss_and_mining": ms["loss_and_mining"],
            "backward": ms["backward"],
            "optimizer": ms["optimizer"],
            # the rest: Lightning's loop, hooks, logging; data loading not hidden behind workers
            "rest (step - compute - data done in workers)": round(
                ms_step - compute - (0.0 if dm.num_workers else data), 2
            ),
        },
        "loadavg_before": [round(x, 2) for x in load_before],
        "loadavg_after": [round(x, 2) for x in os.getloadavg()],
        "peak_rss_mb": round(peak_rss_mb(), 1),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides of the train config (e.g. threads=1)")
    args = ap.parse_args()
    print(json.dumps(measure(args.steps, args.rounds, args.batch, args.override)))


if __name__ == "__main__":
    main()
