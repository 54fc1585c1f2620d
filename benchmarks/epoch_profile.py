"""Where an epoch of ``preset=converged`` goes, and what a second core takes of each part.

Two measurements, each at 1 thread and at 2 threads (``torch.set_num_threads``), in one process:

(a) one whole epoch as the trainer runs it (the suite's trainer, callbacks, logger and checkpointing, the
    validation loss and the validation retrieval), split by a callback into: fetching batches (the data
    path: read, point subset, augmentations, image transform, quantisation, collate), the training steps,
    the validation loop, checkpoint writing and the rest (Lightning's loop, logging, epoch-end hooks);
(b) the same epoch's batches phase by phase: load (cached and uncached), collate, cloud forward, image
    forward, fusion + loss + mining, the backward split exactly into the loss's part (to the descriptors)
    and each branch's part (``torch.autograd.backward`` from the descriptors' gradients), the optimiser step;
    and validation: the loss on the validation tuples (fetching their batches, then the forward and the loss) and
    the retrieval (fetching the validation set's batches, embedding them, the recall computation).

``second_core_share`` per part is 1 - t(2 threads) / t(1 thread): the fraction of that part's one-thread time
that the second core removed (0 when it gains nothing). Prints one JSON object.

    python benchmarks/epoch_profile.py [--batches 40] [--cprofile out.pstats] [--override key=value ...]

``--cprofile`` writes the profile of the 1-thread whole epoch (``python -m pstats out.pstats``) and adds its 25
largest functions by own time to the JSON: where per-step Python overhead would show.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import torch

from _suite import prepared_suite, suite_config
from train_step import timed


class EpochClock:
    """A Lightning callback that stamps the parts of an epoch: batch fetch, step, validation, checkpoints."""

    def __init__(self) -> None:
        import lightning as L

        owner = self

        class _Clock(L.Callback):
            def on_train_epoch_start(self, trainer, pl_module) -> None:  # noqa: ANN001
                owner.t["epoch_start"] = time.perf_counter()
                owner.last_end = time.perf_counter()

            def on_train_batch_start(self, trainer, pl_module, batch, batch_idx) -> None:  # noqa: ANN001
                now = time.perf_counter()
                owner.add("fetch_batches", now - owner.last_end)
                owner.step_start = now

            def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:  # noqa: ANN001
                now = time.perf_counter()
                owner.add("train_steps", now - owner.step_start)
                owner.last_end = now
                owner.samples += batch.batch_size

            def on_validation_start(self, trainer, pl_module) -> None:  # noqa: ANN001
                owner.val_start = time.perf_counter()

            def on_validation_end(self, trainer, pl_module) -> None:  # noqa: ANN001
                owner.add("validation", time.perf_counter() - owner.val_start)

        self.callback = _Clock()
        self.t: dict[str, float] = {}
        self.parts: dict[str, float] = {}
        self.samples = 0
        self.last_end = self.step_start = self.val_start = 0.0

    def add(self, key: str, seconds: float) -> None:
        self.parts[key] = self.parts.get(key, 0.0) + seconds


def whole_epoch(cfg, dm, module, batches: int) -> dict:  # noqa: ANN001
    """Seconds per part of one trainer epoch (``batches`` training batches, the whole validation)."""
    import hydra

    from minklocpp.tasks.common import build_callbacks, build_logger

    clock = EpochClock()
    trainer = hydra.utils.instantiate(
        cfg.trainer,
        callbacks=build_callbacks(cfg) + [clock.callback],
        logger=build_logger(cfg),
        max_epochs=1,
        limit_train_batches=batches,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
    )
    save = trainer.save_checkpoint

    def timed_save(*a, **k):  # noqa: ANN002, ANN003, ANN202
        t0 = time.perf_counter()
        try:
            return save(*a, **k)
        finally:
            clock.add("checkpoints", time.perf_counter() - t0)

    trainer.save_checkpoint = timed_save
    t0 = time.perf_counter()
    trainer.fit(module, datamodule=dm)
    total = time.perf_counter() - t0
    parts = dict(clock.parts)
    parts["rest"] = total - sum(parts.values())
    parts["total"] = total
    return {"seconds": {k: round(v, 3) for k, v in parts.items()}, "samples": clock.samples}


def phases(dm, module, batches: int) -> dict:  # noqa: ANN001
    """Seconds per phase over the first ``batches`` training batches of epoch 0, and the validation retrieval."""
    opt = module.configure_optimizers()
    opt = opt["optimizer"] if isinstance(opt, dict) else opt
    t: dict[str, float] = {}
    dm._epoch = lambda: 0
    loader = dm.train_dataloader()
    ds, collate = loader.dataset, loader.collate_fn
    net = module.net
    n = 0
    for i, idx in enumerate(loader.batch_sampler):
        if i >= batches:
            break
        if ds.cache is not None:
            ds.cache, cache = None, ds.cache
            with timed(t, "load_uncached"):
                [ds[j] for j in idx]
            ds.cache = cache
        with timed(t, "load"):
            samples = [ds[j] for j in idx]
        with timed(t, "collate"):
            b = collate(samples)
        n += b.batch_size
        opt.zero_grad(set_to_none=True)
        with timed(t, "cloud_forward"):
            cloud = net.cloud(b.coords, b.feats, b.batch_size) if net.cloud is not None else None
        with timed(t, "image_forward"):
            image = net.image(b.images) if net.image is not None else None
        with timed(t, "fusion_loss_mining"):
            fused = net.fusion(cloud, image) if net.fusion is not None else None
            out = module.loss({"fused": fused, "cloud": cloud, "image": image}, b.positives_mask, b.negatives_mask)
        leaves = [x for x in (cloud, image) if x is not None]
        with timed(t, "loss_backward"):
            grads = torch.autograd.grad(out.total, leaves, retain_graph=False, allow_unused=True)
        for name, x, g in zip(("cloud", "image"), [cloud, image] if len(leaves) == 2 else leaves, grads):
            if g is not None:
                with timed(t, f"{name}_backward"):
                    torch.autograd.backward(x, g)
        with timed(t, "optimizer"):
            opt.step()
    validation_phases(dm, module, t)
    return {"seconds": {k: round(v, 3) for k, v in t.items()}, "samples": n}


def validation_phases(dm, module, t: dict) -> None:  # noqa: ANN001
    """Adds to ``t`` the validation loop's parts as the trainer runs them (eval mode, inference mode): the tuple
    batches fetched (``val_tuples_fetch``) and their loss (``val_tuples_loss``), the validation set's batches
    fetched (``val_fetch``), embedded (``val_embed``) and its recalls (``val_recall``)."""
    from minklocpp.evaluation.metric import PlaceRecognitionMetric

    net = module.net
    loaders = dm.val_dataloader()
    metric = PlaceRecognitionMetric(dm.layouts["val"], tuple(module.descriptor_names)) if "val" in dm.layouts else None
    net.eval()
    with torch.inference_mode():
        for kind, loader in zip(list(dm.val_loader_kinds), loaders):
            fetch, work = ("val_tuples_fetch", "val_tuples_loss") if kind == "tuples" else ("val_fetch", "val_embed")
            batches = iter(loader)
            while True:
                with timed(t, fetch):
                    vb = next(batches, None)
                if vb is None:
                    break
                with timed(t, work):
                    if kind == "tuples":
                        module._loss(vb)
                    else:
                        metric.update(net(vb).as_dict(), vb.ids)
        if metric is not None:
            with timed(t, "val_recall"):
                metric.compute()
    net.train()


def profiled(run, path: str) -> tuple:  # noqa: ANN001
    """(``run()``'s result, the 25 largest functions by own time) with cProfile on, the stats written to ``path``."""
    import cProfile
    import pstats

    prof = cProfile.Profile()
    result = prof.runcall(run)
    prof.dump_stats(path)
    stats = pstats.Stats(prof).stats  # (file, line, name) -> (calls, primitive calls, own s, cumulative s, callers)
    top = sorted(stats.items(), key=lambda kv: -kv[1][2])[:25]
    return result, [
        {
            "function": f"{Path(k[0]).name}:{k[1]}({k[2]})",
            "calls": v[0],
            "own_s": round(v[2], 3),
            "cumulative_s": round(v[3], 3),
        }
        for k, v in top
    ]


def measure(batches: int, overrides: list[str], cprofile: str | None = None) -> dict:
    out_dir = Path("/tmp/minklocpp_bench_epoch_profile")
    cfg = suite_config("default", ["preset=converged", "threads=1", *overrides], output_dir=str(out_dir))
    load_before = os.getloadavg()
    cpu0, wall0 = os.times(), time.perf_counter()
    result: dict = {"benchmark": "epoch_profile", "preset": "converged", "overrides": overrides, "batches": batches}
    for threads in (1, 2):
        torch.set_num_threads(threads)
        dm, module = prepared_suite(cfg)
        phases(dm, module, 2)  # warm-up: kernel maps, allocator, element cache of the first batches
        result[f"phases_{threads}thread"] = phases(dm, module, batches)
        dm, module = prepared_suite(cfg)
        if cprofile and threads == 1:
            result["epoch_1thread"], result["cprofile_top_own_time"] = profiled(
                lambda: whole_epoch(cfg, dm, module, batches), cprofile
            )
            result["cprofile"] = cprofile
        else:
            result[f"epoch_{threads}thread"] = whole_epoch(cfg, dm, module, batches)
    share = {}
    for kind in ("phases",) if cprofile else ("phases", "epoch"):  # a profiled epoch is slower: no share
        one, two = result[f"{kind}_1thread"]["seconds"], result[f"{kind}_2thread"]["seconds"]
        share[kind] = {k: round(max(0.0, 1 - two[k] / one[k]), 3) for k in one if k in two and one[k] > 0.01}
    result["second_core_share"] = share
    cpu1, wall1 = os.times(), time.perf_counter()
    result["cpu_per_wall"] = round((cpu1.user + cpu1.system - cpu0.user - cpu0.system) / (wall1 - wall0), 2)
    result["loadavg_before"] = [round(x, 2) for x in load_before]
    result["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    result["epoch_batches_full"] = len(dm.train_dataloader().batch_sampler)
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, default=40, help="training batches per measured epoch")
    ap.add_argument("--cprofile", default=None, help="write the 1-thread whole epoch's cProfile stats here")
    ap.add_argument("--override", nargs="*", default=[], help="Hydra overrides of the train config")
    args = ap.parse_args()
    print(json.dumps(measure(args.batches, args.override, args.cprofile)))


if __name__ == "__main__":
    main()
