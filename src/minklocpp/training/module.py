"""The LightningModule: training with the multi-head triplet loss, validation (tuple loss and
active triplets per head, plus retrieval), and test evaluation with the PointNetVLAD protocol."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Callable

import lightning as L
import numpy as np
import torch

from minklocpp.checkpoints import META_KEY, CheckpointMeta, to_plain
from minklocpp.data.batch import Batch
from minklocpp.evaluation.metric import PlaceRecognitionMetric
from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import RecallResult
from minklocpp.heads import HEADS
from minklocpp.losses.triplet import MultiHeadTripletLoss, check_finite_loss
from minklocpp.models.minklocpp import MinkLocPP
from minklocpp.models.pooling import GeM
from minklocpp.run_dir import RunDir
from minklocpp.training.staged_backward import manual_staged_step, step_label, step_schedulers
from minklocpp.training.stats import EpochStats, HeadEpochSummary

log = logging.getLogger(__name__)


class PlaceRecognitionModule(L.LightningModule):
    """Wraps :class:`MinkLocPP` and :class:`MultiHeadTripletLoss`.

    Args:
        net: the network.
        loss: the multi-head triplet loss (None: the module only evaluates; training and the validation
            loss need it).
        optimizer: a partial optimizer (``_partial_: true``) taking ``params=`` parameter groups (None:
            the module only evaluates).
        scheduler: a partial LR scheduler taking the optimizer, stepped once per epoch, or None.
        lr_overrides: learning rate per top-level submodule of ``net`` (``{"image": 1e-4}`` gives
            the image branch its own parameter group; everything else uses the optimizer's lr). A name that is
            not a submodule of ``net`` is refused (ValueError naming it and the submodules); a branch this
            model does not have (``image`` of a cloud-only model, an attribute that is None) is skipped.
        primary: which descriptor selects checkpoints (``val/ar1`` is its validation AR@1);
            None picks fused, else the only branch.
        output_dir: where test results (results.json, descriptors.npz) are written.
        model_config / modality_config / input_config: the plain model config ``net`` was built from, the
            modality, and the evaluation input pipeline; stored in every checkpoint
            (:class:`minklocpp.checkpoints.CheckpointMeta`), so the network can be rebuilt from it alone.
        batch_split_size: None trains with one forward/backward per batch (automatic
            optimisation); an int trains with the staged backward of
            :mod:`minklocpp.training.staged_backward` in chunks of this many elements (manual
            optimisation; same gradients, activation memory of one chunk).
    """

    def __init__(
        self,
        net: MinkLocPP,
        loss: MultiHeadTripletLoss | None = None,
        optimizer: Callable[..., torch.optim.Optimizer] | None = None,
        scheduler: Callable[[torch.optim.Optimizer], Any] | None = None,
        lr_overrides: dict[str, float] | None = None,
        primary: str | None = None,
        output_dir: str | None = None,
        dataset_name: str = "",
        model_config: dict | None = None,
        modality_config: dict | None = None,
        input_config: dict | None = None,
        batch_split_size: int | None = None,
    ) -> None:
        super().__init__()
        self.net, self.loss = net, loss
        if batch_split_size is not None and int(batch_split_size) < 1:
            raise ValueError(f"module.batch_split_size must be null or >= 1, got {batch_split_size}")
        self.batch_split_size = None if batch_split_size is None else int(batch_split_size)
        self.automatic_optimization = self.batch_split_size is None
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.lr_overrides = dict(lr_overrides or {})
        branches = dict(net.named_children())
        unknown = [k for k in self.lr_overrides if k not in branches and getattr(net, str(k), 0) is not None]
        if unknown:
            raise ValueError(
                f"module.lr_overrides.{unknown[0]}: not a submodule of the network; it has "
                f"{', '.join(branches)} (a typo would train every parameter at optimizer.lr)"
            )
        dims = net.descriptor_dims
        self.descriptor_names = list(dims)
        self.primary = primary or ("fused" if "fused" in dims else self.descriptor_names[0])
        if self.primary not in dims:
            raise ValueError(f"primary descriptor '{self.primary}' is not produced by this model (it has {list(dims)})")
        self.output_dir = Path(output_dir) if output_dir else None
        self.dataset_name = dataset_name
        self.model_config = to_plain(model_config)
        self.modality_config = to_plain(dict(modality_config or {}))
        self.input_config = to_plain(dict(input_config or {}))
        # the checkpoint results.json names (set by train.py / eval.py once it is known; else Lightning's)
        self.checkpoint_path: str | None = None
        self.stats = {"train": EpochStats(), "val": EpochStats()}
        self.epoch_summaries: dict[str, dict] = {}
        self._finalized: dict[str, int] = {}
        self._metric: PlaceRecognitionMetric | None = None
        self.best_val_ar1 = float("-inf")
        self.last_results: dict[str, RecallResult] = {}
        # a callback that draws retrievals (training/views.py) sets this on every process for the epochs it
        # draws; the validation descriptors and their layout then stay in last_val_descriptors after the epoch
        self.keep_val_descriptors = False
        self.last_val_descriptors: tuple[dict[str, np.ndarray], EvalLayout] | None = None

    def forward(self, batch: Batch):  # noqa: ANN201
        return self.net(batch)

    def setup(self, stage: str) -> None:
        if stage != "fit" or self.trainer is None or self.trainer.datamodule is None:
            return
        cb = self.trainer.checkpoint_callback
        monitor = getattr(cb, "monitor", None) or ""
        if monitor.startswith("val/ar1") and "val" not in self.trainer.datamodule.layouts:
            raise ValueError(
                f"callbacks.checkpoint.monitor={monitor}, but this dataset has no validation retrieval set, "
                "so it is never logged; set callbacks.checkpoint.monitor=null (the last checkpoint is tested) "
                "or give a validation set"
            )

    # ------------------------------------------------------------------ optimisation
    def configure_optimizers(self):  # noqa: ANN201
        if self.optimizer_factory is None:
            raise ValueError("this module was built for evaluation (no optimizer): it cannot train")
        groups, used = [], set()
        for name, lr in self.lr_overrides.items():
            sub = getattr(self.net, name, None)
            if sub is None:
                continue
            params = [p for p in sub.parameters() if p.requires_grad]
            used |= {id(p) for p in params}
            groups.append({"params": params, "lr": float(lr), "name": name})
        rest = [p for p in self.parameters() if p.requires_grad and id(p) not in used]
        groups.insert(0, {"params": rest, "name": "default"})
        opt = self.optimizer_factory(params=groups)
        if self.scheduler_factory is None:
            return opt
        return {"optimizer": opt, "lr_scheduler": {"scheduler": self.scheduler_factory(opt), "interval": "epoch"}}

    # ------------------------------------------------------------------ training
    def _loss(self, batch: Batch):  # noqa: ANN202
        if self.loss is None:
            raise ValueError(
                "this module was built for evaluation (no loss): it cannot train or compute a validation loss"
            )
        return self.loss(self.net(batch).as_dict(), batch.positives_mask, batch.negatives_mask)

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor | None:
        if not bool(batch.positives_mask.any()) or not bool(batch.negatives_mask.any()):
            log.warning("batch %d has no positive or no negative pair; skipped", batch_idx)
            if not self.automatic_optimization:
                step_schedulers(self, batch_idx)
            return None
        if self.batch_split_size is None:
            out = self._loss(batch)
            check_finite_loss(out, step_label(self, batch_idx))  # NaN / inf: the run stops before the backward
        else:  # checked inside, before the optimiser step
            out = manual_staged_step(self, batch, batch_idx, self.batch_split_size)
        self.stats["train"].update(out)
        bs = batch.batch_size
        log_dict = {"train/loss": out.total.detach(), "train/batch_size": float(bs)}
        for name, s in out.heads.items():
            log_dict[f"train/loss_{name}"] = s.loss.detach()
            log_dict[f"train/active_fraction_{name}"] = s.active_fraction
        self.log_dict(log_dict, on_step=True, on_epoch=False, batch_size=bs)
        if batch.num_skipped:
            self.log(
                "train/skipped_elements",
                float(batch.num_skipped),
                on_step=False,
                on_epoch=True,
                reduce_fx="sum",
                batch_size=1,
            )
        return out.total

    def on_train_epoch_start(self) -> None:
        self.stats["train"].reset()

    def on_train_epoch_end(self) -> None:
        self.finalize_epoch("train")
        for name, module in (("cloud", self.net.cloud), ("image", self.net.image)):
            pool = getattr(module, "pooling", None)
            if isinstance(pool, GeM):
                self.log(f"train/gem_p_{name}", float(pool.p.detach()), on_epoch=True)

    def finalize_epoch(self, split: str) -> dict:
        """The epoch summary of ``split`` (reduced over processes), computed once per epoch and
        logged; callbacks (batch sizing, diagnostics) call this too, in any order."""
        if self._finalized.get(split) == self.current_epoch and split in self.epoch_summaries:
            return self.epoch_summaries[split]
        reduce = None
        if self.trainer is not None and self.trainer.world_size > 1:
            reduce = lambda t: self.trainer.strategy.reduce(t.to(self.device), reduce_op="sum").cpu()  # noqa: E731
        summary = self.stats[split].summary(reduce)
        self.epoch_summaries[split] = summary
        self._finalized[split] = self.current_epoch
        if self.trainer is not None and not self.trainer.sanity_checking and self.logger is not None:
            metrics = {}
            for name, s in summary.items():
                if isinstance(s, HeadEpochSummary):
                    metrics[f"{split}/epoch_active_triplets_{name}"] = s.active
                    metrics[f"{split}/epoch_active_fraction_{name}"] = s.active_fraction
                    metrics[f"{split}/epoch_loss_{name}"] = s.loss
                    metrics[f"{split}/epoch_pos_dist_{name}"] = s.pos_dist
                    metrics[f"{split}/epoch_neg_dist_{name}"] = s.neg_dist
                    metrics[f"{split}/epoch_embedding_norm_{name}"] = s.embedding_norm
            if summary.get("loss") == summary.get("loss"):  # not NaN
                metrics[f"{split}/epoch_loss"] = summary["loss"]
            if self.trainer.is_global_zero:
                self.logger.log_metrics(metrics, step=self.current_epoch)
        return summary

    # ------------------------------------------------------------------ validation
    def _val_kind(self, dataloader_idx: int) -> str:
        kinds = getattr(self.trainer.datamodule, "val_loader_kinds", ["tuples", "eval"])
        return kinds[dataloader_idx]

    def _new_metric(self, layout_name: str, limit: float | int) -> PlaceRecognitionMetric:
        layout = self.trainer.datamodule.layouts[layout_name]
        # smoke runs (fast_dev_run, limit_*_batches) see part of the set: evaluate what was seen
        partial = bool(self.trainer.fast_dev_run) or limit != 1.0
        if partial:
            log.warning(
                "evaluating %s on part of the set only (fast_dev_run / limit_*_batches): numbers are not comparable",
                layout_name,
            )
        return PlaceRecognitionMetric(layout, tuple(self.descriptor_names), allow_partial=partial).to(self.device)

    def on_validation_epoch_start(self) -> None:
        self.stats["val"].reset()
        self.last_val_descriptors = None
        layouts = self.trainer.datamodule.layouts
        self._metric = self._new_metric("val", self.trainer.limit_val_batches) if "val" in layouts else None

    def validation_step(self, batch: Batch, batch_idx: int, dataloader_idx: int = 0) -> None:
        if self._val_kind(dataloader_idx) == "tuples":
            out = self._loss(batch)
            self.stats["val"].update(out)
            if out.total is not None:
                self.log(
                    "val/loss",
                    out.total,
                    on_step=False,
                    on_epoch=True,
                    batch_size=batch.batch_size,
                    add_dataloader_idx=False,
                    sync_dist=True,
                )
        else:
            self._metric.update(self.net(batch).as_dict(), batch.ids)

    def on_validation_epoch_end(self) -> None:
        self.finalize_epoch("val")
        if self._metric is None or self.trainer.sanity_checking:
            return
        results = self._metric.compute()
        if self.keep_val_descriptors:  # synchronises: every process takes part
            self.last_val_descriptors = (self._metric.ordered_descriptors(), self._metric.evaluated_layout)
        self._metric.reset()
        for name, r in results.items():
            self.log(f"val/ar1_{name}", r.ar1, sync_dist=False)
            self.log(f"val/ar1p_{name}", r.ar1p, sync_dist=False)
        ar1 = results[self.primary].ar1
        self.best_val_ar1 = max(self.best_val_ar1, ar1)
        self.log("val/ar1", ar1)
        self.log("val/ar1_best", self.best_val_ar1)
        if self.trainer.is_global_zero:
            log.info(self.epoch_line(results))

    def epoch_line(self, results: dict[str, RecallResult]) -> str:
        """One console line per epoch: losses, active triplets per head (train / val), batch size, val AR@1."""
        tr, va = self.epoch_summaries.get("train", {}), self.epoch_summaries.get("val", {})
        heads = [h for h in HEADS if isinstance(tr.get(h), HeadEpochSummary)]

        def frac(s: dict, h: str) -> str:
            v = s.get(h)
            return f"{v.active_fraction:.2f}" if isinstance(v, HeadEpochSummary) and v.triplets > 0 else "n/a"

        act = " ".join(f"{h} {frac(tr, h)}/{frac(va, h)}" for h in heads)
        ar1 = " ".join(f"{k} {r.ar1:.1f}" for k, r in results.items())
        bs = getattr(self.trainer.datamodule, "batch_size", "?")
        return (
            f"epoch {self.current_epoch}: loss train {tr.get('loss', float('nan')):.4f} "
            f"val {va.get('loss', float('nan')):.4f} | "
            f"active triplets train/val {act} | batch {bs} | val AR@1 {ar1}"
        )

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        # what eval.py, index.py and the localiser need to rebuild the network from the checkpoint alone
        checkpoint[META_KEY] = CheckpointMeta(
            self.model_config,
            self.modality_config,
            self.input_config,
            dict(self.net.descriptor_dims),
            self.best_val_ar1,
        ).to_dict()

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        self.best_val_ar1 = CheckpointMeta.from_checkpoint(checkpoint).best_val_ar1

    # ------------------------------------------------------------------ test
    def on_test_epoch_start(self) -> None:
        self._metric = self._new_metric(self.trainer.datamodule.test_set, self.trainer.limit_test_batches)

    def test_step(self, batch: Batch, batch_idx: int) -> None:
        self._metric.update(self.net(batch).as_dict(), batch.ids)

    def on_test_epoch_end(self) -> None:
        results = self._metric.compute()
        self.last_results = results
        for name, r in results.items():
            self.log(f"test/ar1_{name}", r.ar1)
            self.log(f"test/ar1p_{name}", r.ar1p)
        descriptors = self._metric.ordered_descriptors()  # synchronises: every process takes part
        self.last_descriptors, self.last_layout = descriptors, self._metric.evaluated_layout
        if self.trainer.is_global_zero:
            self._log_recall_figure(results)
            if self.output_dir is not None:
                self.write_results(self.output_dir, results, self._metric.evaluated_layout, descriptors)
        self._metric.reset()

    def _log_recall_figure(self, results: dict[str, RecallResult]) -> None:
        if self.logger is None or not hasattr(self.logger.experiment, "add_figure"):
            return
        from minklocpp.reporting.plots import recall_curve_figure

        self.logger.experiment.add_figure(
            "test/recall_at_n", recall_curve_figure(results), global_step=self.global_step
        )

    def write_results(
        self, out_dir: Path, results: dict[str, RecallResult], layout: EvalLayout, descs: dict[str, np.ndarray]
    ) -> None:
        """results.json and descriptors.npz (schemas in docs/run_directory.md)."""
        out_dir.mkdir(parents=True, exist_ok=True)
        ckpt = self.checkpoint_path or getattr(self.trainer, "ckpt_path", None)
        doc = {
            "dataset": self.dataset_name,
            "checkpoint": str(ckpt) if ckpt else None,
            "primary": self.primary,
            # the validation AR@1 (primary descriptor) the checkpoint was selected on
            "val_ar1_best": self.best_val_ar1 if np.isfinite(self.best_val_ar1) else None,
            **{name: r.to_dict() for name, r in results.items()},
        }
        run = RunDir(out_dir)
        run.write_results(doc)
        arrays = {
            "run": layout.run.astype(np.int64),
            "is_query": layout.is_query.astype(bool),
            "position": layout.position.astype(np.float64),
            "rel_path": np.asarray(layout.rel_path, dtype=str),
        }
        arrays.update({name: d.astype(np.float32) for name, d in descs.items()})
        run.write_descriptors(arrays)
