"""The LightningDataModule: prepared benchmark files -> training, validation and evaluation loaders."""

from __future__ import annotations

import logging

import lightning as L
import numpy as np
from torch.utils.data import DataLoader, DistributedSampler

from minklocpp.arguments import number
from minklocpp.data.benchmark import Benchmark, PreparedFiles
from minklocpp.data.datasets import Collate, Element, ElementCache, ImageLookup, PlaceDataset
from minklocpp.data.formats import read_lidar2image_index
from minklocpp.data.preflight import preflight_datamodule
from minklocpp.data.quantize import quantizer_from_spec
from minklocpp.data.sampler import PairBatchSampler
from minklocpp.data.transforms import ComposeCloud, ImageTransform
from minklocpp.data.tuples import TrainingTuple, load_evaluation_sets, load_training_tuples
from minklocpp.data.layout import EvalLayout

log = logging.getLogger(__name__)


class PlaceRecognitionDataModule(L.LightningDataModule):
    """Training batches of positive pairs (resizable between epochs), validation (tuple loss +
    retrieval on the validation set) and test (retrieval on the test set) loaders.

    Args:
        benchmark: where the data is and how to prepare it (:mod:`minklocpp.data.benchmark`).
        name: the dataset name written into results.
        use_cloud, use_image: modalities to load (set by the ``modality`` config group).
        num_points: points per stored submap (4096); max_points: random subset used (speed knob).
        quantization_step: voxel size for the sparse clouds.
        quantizer: another quantiser (metric voxels, cylindrical cells: :mod:`minklocpp.data.quantize`),
            or a spec of one, instead of the cube of ``quantization_step``; None: the cube.
        batch_size: initial training batch size (the dynamic batch-size callback grows it;
            it is saved in checkpoints through :meth:`state_dict`).
        positives_per_place: training batches are filled this many elements of one place at a time (2: pairs,
            the authors' sampler; more: an anchor and that many minus one of its positives,
            :func:`minklocpp.data.sampler.generate_place_batches`); validation batches stay pairs.
        val_batch_size: batch size of the validation tuple batches (never grows).
        eval_batch_size: batch size for embedding evaluation sets.
        cloud_augment / batch_augment / val_batch_augment: per-element and per-batch cloud
            augmentation (training), and the per-batch one of the validation tuples.
        train_image_transform / eval_image_transform: image transforms.
        train_image_choices: in training an image is drawn among this many closest (20)...
        train_image_window_s: ...taken within ± this many seconds of the submap (null: any); the
            validation tuples draw the same way, with a fixed seed, so the validation loss and
            active triplets measure what training optimises.
        skip_bad: skip (and count) elements that fail to load instead of stopping.
        prepare_if_missing: build missing prepared files in :meth:`prepare_data`; otherwise fail.
        test_set: the evaluation set the test loop uses (``test``, or ``val``).
        num_workers: DataLoader worker processes of every loader (0: loading runs between the steps); ``auto``:
            none, except that the training loader gets one from the second epoch on while a core is spare
            (:class:`minklocpp.training.loader_workers.SpareCoreWorker` sets :attr:`train_num_workers`
            between epochs). Workers change no batch: every random draw is seeded per element and per batch.
        cache_mb: memory budget of the :class:`ElementCache` the training and validation loaders share across
            epochs (each submap file read and each image decoded and resized once; the random point subset,
            augmentation and normalisation stay per epoch, so batches are the same as without it); 0: off.
    """

    def __init__(
        self,
        benchmark: Benchmark,
        name: str = "",
        use_cloud: bool = True,
        use_image: bool = True,
        num_points: int | None = 4096,
        max_points: int | None = None,
        quantization_step: float = 0.01,
        batch_size: int = 8,
        positives_per_place: int = 2,
        val_batch_size: int = 160,
        eval_batch_size: int = 32,
        num_workers: int | str = 0,
        seed: int = 0,
        cloud_augment: ComposeCloud | None = None,
        batch_augment: ComposeCloud | None = None,
        val_batch_augment: ComposeCloud | None = None,
        train_image_transform: ImageTransform | None = None,
        eval_image_transform: ImageTransform | None = None,
        train_image_choices: int = 20,
        train_image_window_s: float | None = None,
        skip_bad: bool = False,
        prepare_if_missing: bool = True,
        pin_memory: bool = False,
        test_set: str = "test",
        quantizer=None,  # noqa: ANN001 - a quantiser or its spec
        cache_mb: float = 512.0,
    ) -> None:
        super().__init__()
        self.positives_per_place = number("positives_per_place", positives_per_place, integer=True, minimum=2)
        self.batch_size = number("batch_size", batch_size, integer=True, minimum=4)
        self.val_batch_size = number("val_batch_size", val_batch_size, integer=True, minimum=4)
        self.eval_batch_size = number("eval_batch_size", eval_batch_size, integer=True, minimum=1)
        self.quantization_step = number("quantization_step", quantization_step, minimum=0, strict_min=True)
        self.num_points = number("num_points", num_points, integer=True, minimum=1, nullable=True)
        self.max_points = number("max_points", max_points, integer=True, minimum=1, nullable=True)
        self.auto_workers = isinstance(num_workers, str) and num_workers.lower() == "auto"
        if isinstance(num_workers, str) and not self.auto_workers:
            raise ValueError(f"num_workers must be an integer >= 0 or auto, got {num_workers!r}")
        self.num_workers = 0 if self.auto_workers else number("num_workers", num_workers, integer=True, minimum=0)
        # workers of the training loader built next (None: num_workers); SpareCoreWorker sets it between epochs
        self.train_num_workers: int | None = None
        self.seed = number("seed", seed, integer=True)
        self.train_image_choices = number("train_image_choices", train_image_choices, integer=True, minimum=1)
        self.train_image_window_s = number("train_image_window_s", train_image_window_s, minimum=0, nullable=True)
        cache_mb = number("cache_mb", cache_mb, minimum=0)
        self.benchmark = benchmark
        self.name = name
        self.use_cloud, self.use_image = bool(use_cloud), bool(use_image)
        self.quantizer = quantizer_from_spec(quantizer)
        self.cloud_augment, self.batch_augment, self.val_batch_augment = cloud_augment, batch_augment, val_batch_augment
        self.train_image_transform = train_image_transform or ImageTransform()
        self.eval_image_transform = eval_image_transform or ImageTransform()
        self.skip_bad, self.prepare_if_missing, self.pin_memory = skip_bad, prepare_if_missing, pin_memory
        self.test_set = test_set
        self.element_cache = ElementCache(cache_mb) if cache_mb > 0 else None
        self.files: PreparedFiles | None = None
        self.train_tuples: dict[int, TrainingTuple] | None = None
        self.val_tuples: dict[int, TrainingTuple] | None = None
        self.layouts: dict[str, EvalLayout] = {}
        self._images: ImageLookup | None = None
        self.train_sampler: PairBatchSampler | None = None
        self.val_loader_kinds: list[str] = []

    # ------------------------------------------------------------------ lifecycle
    def prepare_data(self) -> None:
        if self.benchmark.is_prepared():
            return
        if not self.prepare_if_missing:
            raise FileNotFoundError("the benchmark is not prepared; run `python src/prepare.py data=<name>` first")
        log.info("preparing the benchmark (first use)")
        self.benchmark.prepare(progress=True)

    def setup(self, stage: str | None = None) -> None:
        if self.files is not None:
            return
        self.files = f = self.benchmark.files()
        if self.use_image:
            if not f.image_root or not f.lidar2image:
                raise ValueError("use_image is set but the benchmark has no image_root / lidar2image index")
            self._images = ImageLookup(f.image_root, f.image_pattern, read_lidar2image_index(f.lidar2image))
        if f.train_tuples:
            self.train_tuples = load_training_tuples(f.train_tuples, f.cloud_root)
        if f.val_tuples:
            self.val_tuples = load_training_tuples(f.val_tuples, f.cloud_root)
        for name, files in f.eval_sets.items():
            self.layouts[name] = EvalLayout.from_pnv(*load_evaluation_sets(files.database, files.query))
        preflight_datamodule(self, stage)  # every file the loaders will read, before the first batch

    # ------------------------------------------------------------------ state (checkpointed)
    def state_dict(self) -> dict:
        return {"batch_size": self.batch_size}

    def load_state_dict(self, state: dict) -> None:
        self.batch_size = int(state["batch_size"])
        if self.train_sampler is not None:
            self.train_sampler.batch_size = self.batch_size

    def set_batch_size(self, batch_size: int) -> None:
        """Used by the dynamic batch-size callback; applies from the next epoch."""
        if self.train_sampler is not None:
            self.train_sampler.batch_size = self.batch_size

    # ------------------------------------------------------------------ loaders
    def _world(self) -> tuple[int, int]:
        t = self.trainer
        return (t.global_rank, t.world_size) if t is not None else (0, 1)

    def _epoch(self) -> int:
        return self.trainer.current_epoch if self.trainer is not None else 0

    def _dataset(
        self,
        elements: list[Element],
        train: bool,
        image_transform: ImageTransform,
        image_choices: int,
        cached: bool = False,
    ) -> PlaceDataset:
        return PlaceDataset(
            elements,
            self.files.cloud_root,
            self._images,
            self.use_cloud,
            self.use_image,
            self.num_points,
            self.max_points,
            cloud_transform=self.cloud_augment if train else None,
            image_transform=image_transform,
            image_choices=image_choices,
            image_window_s=self.train_image_window_s,
            train=train,
            seed=self.seed,
            skip_bad=self.skip_bad,
            cache=self.element_cache if cached else None,
        )

    def _loader(self, dataset: PlaceDataset, collate: Collate, workers: int | None = None, **kw) -> DataLoader:
        workers = self.num_workers if workers is None else workers
        return DataLoader(dataset, collate_fn=collate, num_workers=workers, pin_memory=self.pin_memory, **kw)

    @staticmethod
    def _elements(tuples: dict[int, TrainingTuple]) -> list[Element]:
        return [Element(t.rel_scan_filepath, (float(t.position[0]), float(t.position[1]))) for t in tuples.values()]

    def train_dataloader(self) -> DataLoader:
        if self.train_tuples is None:
            raise ValueError("this benchmark has no training tuples (evaluation only)")
        epoch = self._epoch()
        rank, world = self._world()
        ds = self._dataset(
            self._elements(self.train_tuples), True, self.train_image_transform, self.train_image_choices, cached=True
        )
        ds.set_epoch(epoch)
        positives = [t.positives for t in self.train_tuples.values()]
        self.train_sampler = PairBatchSampler(
            positives, self.batch_size, self.seed, None, rank, world, self.positives_per_place
        )
        self.train_sampler.set_epoch(epoch)
        collate = Collate(self.quantization_step, self.train_tuples, self.batch_augment, self.seed, self.quantizer)
        collate.epoch = epoch
        return self._loader(ds, collate, self.train_num_workers, batch_sampler=self.train_sampler)

    def val_tuple_dataloader(self) -> DataLoader:
        """Validation tuples in fixed pair batches (the loss and active-triplet statistics)."""
        rank, world = self._world()
        ds = self._dataset(
            self._elements(self.val_tuples), False, self.eval_image_transform, self.train_image_choices, cached=True
        )
        sampler = PairBatchSampler(
            [t.positives for t in self.val_tuples.values()], self.val_batch_size, self.seed + 1, 0, rank, world
        )
        return self._loader(
            ds,
            Collate(self.quantization_step, self.val_tuples, self.val_batch_augment, self.seed + 1, self.quantizer),
            batch_sampler=sampler,
        )

    def eval_dataloader(self, name: str) -> DataLoader:
        """All elements of evaluation set ``name`` in layout order (element id = batch ``ids``)."""
        if name not in self.layouts:
            raise KeyError(f"unknown evaluation set '{name}'; this benchmark has {sorted(self.layouts)}")
        layout = self.layouts[name]
        elements = [Element(p, (float(x[0]), float(x[1]))) for p, x in zip(layout.rel_path, layout.position)]
        ds = self._dataset(elements, False, self.eval_image_transform, 1, cached=name == "val")  # read every epoch
        rank, world = self._world()
        sampler = DistributedSampler(ds, num_replicas=world, rank=rank, shuffle=False) if world > 1 else None
        return self._loader(
            ds,
            Collate(self.quantization_step, quantizer=self.quantizer),
            batch_size=self.eval_batch_size,
            sampler=sampler,
            shuffle=False,
        )

    def element_dataloader(self, name: str, which: str = "all", corruption=None) -> DataLoader:  # noqa: ANN001
        """Elements of evaluation set ``name`` in layout order, single process: ``which`` = all |
        database | queries; ``corruption`` degrades them (robustness evaluation). Batch ``ids`` are
        positions within the selected elements."""
        layout = self.layouts[name]
        sel = {
            "all": np.arange(len(layout)),
            "database": np.flatnonzero(~layout.is_query),
            "queries": np.flatnonzero(layout.is_query),
        }[which]
        elements = [
            Element(layout.rel_path[i], (float(layout.position[i][0]), float(layout.position[i][1]))) for i in sel
        ]
        ds = self._dataset(elements, False, self.eval_image_transform, 1)
        ds.corruption = corruption
        ds.corrupt = np.ones(len(elements), dtype=bool) if corruption is not None else None
        return self._loader(
            ds,
            Collate(self.quantization_step, quantizer=self.quantizer),
            batch_size=self.eval_batch_size,
            shuffle=False,
        )

    def val_dataloader(self) -> list[DataLoader]:
        """[validation tuples, validation retrieval set]; ``val_loader_kinds`` names them."""
        loaders, self.val_loader_kinds = [], []
        if self.val_tuples is not None:
            loaders.append(self.val_tuple_dataloader())
            self.val_loader_kinds.append("tuples")
        if "val" in self.layouts:
            loaders.append(self.eval_dataloader("val"))
            self.val_loader_kinds.append("eval")
        return loaders

    def test_dataloader(self) -> DataLoader:
        return self.eval_dataloader(self.test_set)
