"""The PointNetVLAD protocol as a torchmetrics `Metric`, correct under multi-process DDP.

Each process accumulates the descriptors of the evaluation elements it embedded, with their element ids
(rows of an `EvalLayout`). torchmetrics gathers the ``cat`` list states of all processes before
`compute`, which de-duplicates the ids (a ``DistributedSampler`` pads its shards by repeating elements),
checks that every element was seen, orders the descriptors by id and runs `evaluate`.

`compute` returns a dict of `RecallResult` rather than tensors, so it is called by hand at the end of a
validation epoch (``results = metric.compute(); self.log("val/oxford/recall_at_1", results["fused"].ar1)``).
Every process must take part in `compute` / `ordered_descriptors` (they synchronise); every process must
also have seen at least one batch, which a ``DistributedSampler`` guarantees when N >= world size.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torchmetrics import Metric
from torchmetrics.utilities import dim_zero_cat

from minklocpp.data.layout import EvalLayout
from minklocpp.evaluation.protocol import NUM_NEIGHBORS, RecallResult, evaluate
from minklocpp.heads import HEADS

DEFAULT_NAMES = HEADS


class PlaceRecognitionMetric(Metric):
    """AR@1 / AR@1% / Recall@N of one evaluation set, for each descriptor name (e.g. fused, cloud, image)."""

    is_differentiable = False
    higher_is_better = True
    full_state_update = False

    def __init__(
        self,
        layout: EvalLayout,
        names: Sequence[str] = DEFAULT_NAMES,
        num_neighbors: int = NUM_NEIGHBORS,
        allow_partial: bool = False,
        **kwargs: Any,
    ) -> None:
        """Create the metric with one pair of ``cat`` list states (descriptors, ids) per name.

        Args:
            layout: the evaluation set; element ids index its rows.
            names: descriptor names to accumulate (keys of the dicts given to `update`).
            num_neighbors: retrieval depth (25 in the protocol).
            allow_partial: evaluate on the elements seen so far (``EvalLayout.subset``) instead of
                raising when some were never seen (smoke runs with ``fast_dev_run`` / ``limit_*_batches``).
            **kwargs: passed to `torchmetrics.Metric` (e.g. ``compute_on_cpu``, ``process_group``).
        """
        super().__init__(**kwargs)
        names = tuple(names)
        if not names or len(set(names)) != len(names):
            raise ValueError(f"names must be non-empty and unique, got {names}")
        for name in names:
            if not isinstance(name, str) or not name.isidentifier():
                raise ValueError(f"descriptor name {name!r} must be a valid identifier")
        self.layout = layout
        self.names = names
        self.num_neighbors = int(num_neighbors)
        self.allow_partial = bool(allow_partial)
        self._seen: np.ndarray | None = None
        for name in names:
            self.add_state(f"desc_{name}", default=[], dist_reduce_fx="cat")
            self.add_state(f"ids_{name}", default=[], dist_reduce_fx="cat")

    def update(self, descriptors: Mapping[str, torch.Tensor | None], element_ids: torch.Tensor) -> None:
        """Accumulate one batch.

        Args:
            descriptors: name -> (B, D) float tensor, or None when the model has no such output; names
                not configured are ignored.
            element_ids: (B,) integer tensor of layout rows, in ``[0, N)``.
        """
        if not isinstance(element_ids, torch.Tensor) or element_ids.ndim != 1:
            raise ValueError(f"element_ids must be a 1-D tensor, got {type(element_ids).__name__}")
        if element_ids.dtype.is_floating_point or element_ids.dtype.is_complex or element_ids.dtype == torch.bool:
            raise ValueError(f"element_ids must be an integer tensor, got dtype {element_ids.dtype}")
        n = len(self.layout)
        if len(element_ids) and (int(element_ids.min()) < 0 or int(element_ids.max()) >= n):
            raise ValueError(
                f"element_ids must lie in [0, {n}), got [{int(element_ids.min())}, {int(element_ids.max())}]"
            )
        ids = element_ids.detach().to(torch.long)
        for name in self.names:
            d = descriptors.get(name)
            if d is None:
                continue
            if not isinstance(d, torch.Tensor) or d.ndim != 2 or d.shape[0] != len(ids):
                shape = tuple(d.shape) if isinstance(d, torch.Tensor) else type(d).__name__
                raise ValueError(f"descriptors[{name!r}] must be a ({len(ids)}, D) tensor, got {shape}")
            getattr(self, f"desc_{name}").append(d.detach())
            getattr(self, f"ids_{name}").append(ids.to(d.device))

    def compute(self) -> dict[str, RecallResult]:
        """Results per name over all processes; names never given a descriptor are omitted."""
        ordered = self._ordered()
        return {name: evaluate(self.evaluated_layout, d, self.num_neighbors, name=name) for name, d in ordered.items()}

    @property
    def evaluated_layout(self) -> EvalLayout:
        """The layout the last compute used: the full one, or the seen subset with ``allow_partial``."""
        return self.layout if self._seen is None else self.layout.subset(self._seen)

    def ordered_descriptors(self) -> dict[str, np.ndarray]:
        """Gathered descriptors per name as (N, D) float arrays in layout order (for ``descriptors.npz``).

        Synchronises across processes like `compute`; call it on every process.
        """
        with self.sync_context(dist_sync_fn=self.dist_sync_fn, should_sync=self._to_sync, should_unsync=True):
            return self._ordered()

    def _ordered(self) -> dict[str, np.ndarray]:
        """De-duplicate by element id, check completeness and order by id (on the synchronised states)."""
        n = len(self.layout)
        out: dict[str, np.ndarray] = {}
        for name in self.names:
            desc_state = getattr(self, f"desc_{name}")
            ids_state = getattr(self, f"ids_{name}")
            if isinstance(desc_state, list) and not desc_state:
                continue
            desc = dim_zero_cat(desc_state).detach().cpu()
            ids = dim_zero_cat(ids_state).detach().cpu().to(torch.long).numpy()
            if desc.numel() == 0 and len(ids) == 0:
                continue
            if desc.ndim != 2 or desc.shape[0] != len(ids):
                raise ValueError(f"{name}: {tuple(desc.shape)} descriptors for {len(ids)} element ids")
            uniq, first = np.unique(ids, return_index=True)  # sorted ids, first occurrence of each
            self._seen = None
            if len(uniq) != n and self.allow_partial:
                self._seen = uniq
            elif len(uniq) != n:
                missing = np.setdiff1d(np.arange(n), uniq)
                raise ValueError(
                    f"{name}: {len(missing)} of the {n} evaluation elements were never seen "
                    f"(first missing ids: {missing[:10].tolist()}); evaluate every element of the layout"
                )
            arr = desc[torch.from_numpy(first)]
            if arr.dtype in (torch.float16, torch.bfloat16):
                arr = arr.to(torch.float32)
            out[name] = arr.numpy()
        return out
