"""Staged ("multistaged") backward for batches too large for one forward pass with gradients.

The procedure of Revaud et al. (ICCV 2019) that MinkLoc3Dv2 uses for its batches of 2048:

1. embed the whole batch chunk by chunk without gradients (only the (B, D) descriptors are kept);
2. compute the loss on those descriptors and its gradient with respect to them;
3. run the network again chunk by chunk with gradients and back-propagate the stored descriptor
   gradients into the parameters (gradients accumulate over the chunks).

Exactness: the parameter gradients equal those of one backward through the same chunked forward
(``loss(cat(net(chunk) for chunk in chunks))``), so they equal the full-batch backward for any
network whose descriptors do not depend on the other elements of their chunk (no dropout; BatchNorm
in eval mode). **BatchNorm in train mode** normalises each chunk with the chunk's own statistics,
both in stage 1 and in stage 3, so the stages agree with each other but not with a single forward of
the whole batch; the running statistics are updated once per chunk in stage 3 (stage 1's updates are
undone here; the authors' code updates them in both stages). Memory: stage 1 keeps no graph, stage 3
holds the graph of one chunk at a time, so the activation memory is that of a batch of
``chunk_size`` plus the (B, D) descriptors and the (B, B) loss matrices.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Callable

import torch
from torch import nn

from minklocpp.data.batch import Batch
from minklocpp.losses.triplet import LossOutput, check_finite_loss

if TYPE_CHECKING:
    import lightning as L


def split_batch(batch: Batch, chunk_size: int) -> list[Batch]:
    """Consecutive chunks of at most ``chunk_size`` elements (the last may be smaller).

    Each chunk renumbers its voxels' batch index from 0 and keeps the diagonal blocks of the masks.
    """
    if int(chunk_size) < 1:
        raise ValueError(f"chunk size must be >= 1, got {chunk_size}")
    b = batch.batch_size
    chunks = []
    for lo in range(0, b, int(chunk_size)):
        hi = min(lo + int(chunk_size), b)
        coords = feats = None
        if batch.coords is not None:
            keep = (batch.coords[:, 0] >= lo) & (batch.coords[:, 0] < hi)
            coords = batch.coords[keep].clone()
            coords[:, 0] -= lo
            feats = batch.feats[keep]
        sl = slice(lo, hi)

        def rows(x: torch.Tensor | None) -> torch.Tensor | None:
            return None if x is None else x[sl]

        def block(m: torch.Tensor | None) -> torch.Tensor | None:
            return None if m is None else m[sl, sl]

        chunks.append(
            replace(
                batch,
                coords=coords,
                feats=feats,
                images=rows(batch.images),
                positions=batch.positions[sl],
                ids=batch.ids[sl],
                positives_mask=block(batch.positives_mask),
                negatives_mask=block(batch.negatives_mask),
                has_cloud=rows(batch.has_cloud),
                has_image=rows(batch.has_image),
                num_skipped=0,
            )
        )
    return chunks


def _embed(net: nn.Module, chunk: Batch) -> dict[str, torch.Tensor | None]:
    return net(chunk).as_dict()


def staged_backward(
    net: nn.Module,
    batch: Batch,
    loss: Callable[..., LossOutput],
    chunk_size: int,
    backward: Callable[[torch.Tensor], None] | None = None,
) -> LossOutput:
    """Loss of ``batch`` and its parameter gradients accumulated into ``.grad``, in chunks of ``chunk_size``.

    Args:
        net: maps a :class:`Batch` to descriptors with ``.as_dict()`` (name -> (b, D) or None).
        batch: B elements with their (B, B) positives / negatives masks.
        loss: ``loss(descriptors, positives_mask, negatives_mask) -> LossOutput`` (the multi-head loss).
        chunk_size: elements per forward pass with gradients.
        backward: runs the backward of a scalar (default ``Tensor.backward``; Lightning's
            ``manual_backward`` applies the precision plugin's scaling).

    Returns:
        The loss output of the whole batch (``total`` detached; None when no head has weight).
    """
    backward = backward if backward is not None else torch.Tensor.backward
    chunks = split_batch(batch, chunk_size)
    # stage 1: descriptors without a graph; BatchNorm running statistics are restored afterwards, so
    # stage 3 alone updates them
    buffers = [(b, b.detach().clone()) for b in net.buffers()]
    with torch.no_grad():
        parts = [_embed(net, c) for c in chunks]
    with torch.no_grad():
        for b, saved in buffers:
            b.copy_(saved)
    names = list(parts[0])
    full = {n: torch.cat([p[n] for p in parts]) if parts[0][n] is not None else None for n in names}
    # stage 2: the loss and its gradient with respect to the descriptors
    leaves = {n: d.detach().requires_grad_(True) for n, d in full.items() if d is not None}
    out = loss({n: leaves.get(n) for n in names}, batch.positives_mask, batch.negatives_mask)
    if out.total is None or not out.total.requires_grad:
        return out
    used = list(leaves)
    grads = torch.autograd.grad(out.total, [leaves[n] for n in used], allow_unused=True)
    grads = {n: g for n, g in zip(used, grads) if g is not None}
    out.total = out.total.detach()
    for stats in out.heads.values():
        stats.loss = stats.loss.detach()
    # stage 3: per chunk, back-propagate sum(descriptor * its gradient), whose gradient with respect
    # to the descriptor is exactly the stored one
    lo = 0
    for chunk in chunks:
        d = _embed(net, chunk)
        n = chunk.batch_size
        terms = [(d[k] * g[lo : lo + n]).sum() for k, g in grads.items() if d[k] is not None and d[k].requires_grad]
        if terms:
            backward(torch.stack(terms).sum())
        lo += n
    return out


def manual_staged_step(module: "L.LightningModule", batch: Batch, batch_idx: int, chunk_size: int) -> LossOutput:
    """One optimisation step of a LightningModule in manual optimisation with :func:`staged_backward`.

    The module needs ``net``, ``loss`` and ``automatic_optimization = False``. Learning-rate schedulers
    are stepped here (:func:`step_schedulers`), as Lightning does not in manual optimisation.
    """
    trainer = module.trainer
    if trainer.world_size > 1:
        raise RuntimeError(
            "module.batch_split_size (staged backward) is not supported with more than one process; "
            "set module.batch_split_size=null or train on one device"
        )
    opt = module.optimizers()
    opt.zero_grad()
    out = staged_backward(module.net, batch, module.loss, chunk_size, backward=module.manual_backward)
    check_finite_loss(out, step_label(module, batch_idx))  # before the step: the weights stay as they were
    if out.total is not None:
        opt.step()
    step_schedulers(module, batch_idx)
    return out


def step_label(module: "L.LightningModule", batch_idx: int) -> str:
    """``step <global step> (epoch <e>, batch <b>)``: where a training message happened."""
    return f"step {module.global_step} (epoch {module.current_epoch}, batch {batch_idx})"


def step_schedulers(module: "L.LightningModule", batch_idx: int) -> None:
    """Step the module's schedulers as Lightning's automatic optimisation would: interval ``step``
    after every training batch, ``epoch`` after the epoch's last one (every ``frequency``). Stepping
    before validation, the checkpoint written at the end of validation holds the stepped schedule.
    Call it also for a training batch that is skipped."""
    trainer = module.trainer
    last = batch_idx + 1 >= trainer.num_training_batches
    for cfg in trainer.lr_scheduler_configs:
        if cfg.interval == "step" and (batch_idx + 1) % cfg.frequency == 0:
            cfg.scheduler.step()
        elif cfg.interval == "epoch" and last and (trainer.current_epoch + 1) % cfg.frequency == 0:
            cfg.scheduler.step()
