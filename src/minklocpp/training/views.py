"""What TensorBoard shows of a run beyond its scalars (docs/tensorboard.md):

* **HPARAMS**: the run's compared hyperparameters (config group choices and values) and the names of its final
  metrics (validation and test AR@1 / AR@1% per head, the dominating-modality verdict), written once at the
  start of training, so every run of a sweep is one row of the HPARAMS tab; the values are the last points of
  those scalar tags. A resumed run does not write them again (the callback's state in the checkpoint says so).
* **Retrieval galleries** ``gallery/val/qNN`` every ``gallery_every_n_epochs`` validations and
  ``gallery/test/qNN`` at test: a fixed set of queries chosen by identity, their top-5 per head
  (:mod:`minklocpp.reporting.gallery`).
* **Failure map** ``maps/test`` (:mod:`minklocpp.reporting.maps`) and the **embedding projector** (each head's test
  descriptors with a sprite and metadata: :mod:`minklocpp.reporting.projector`) at test.

Everything is drawn from the descriptors the module computes anyway, the layout and the dataset's files.
"""

from __future__ import annotations

import io
import logging
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import yaml

from minklocpp.data.layout import EvalLayout
from minklocpp.heads import BRANCHES, HEADS
from minklocpp.io import atomic_write
from minklocpp.reporting.gallery import choose_queries, render_query
from minklocpp.reporting.maps import failure_map, figure_rgb
from minklocpp.reporting.projector import METADATA_HEADER, projector_elements, projector_metadata, sprite_cells
from minklocpp.reporting.retrievals import Retrievals, compute_retrievals
from minklocpp.reporting.thumbnails import ElementThumbnails
from minklocpp.training.diagnostics import DominatingModalityDiagnostics

log = logging.getLogger(__name__)

DOMINATING_CODE = {"cloud": -1.0, None: 0.0, "image": 1.0}
"""``diagnostics/dominating``: -1 the cloud branch dominates, 0 neither, +1 the image branch."""


def hparam_metric_tags() -> list[str]:
    """The scalar tags every run declares as its HPARAMS metrics (the same list for every model, so the rows
    of a sweep share their columns; a head a model lacks stays empty)."""
    tags = ["val/ar1_best"]
    for split in ("val", "test"):
        for metric in ("ar1", "ar1p"):
            tags += [f"{split}/{metric}_{h}" for h in HEADS]
    return tags + ["diagnostics/dominating", "diagnostics/gap_image_minus_cloud"]


def hparam_value(value: Any) -> bool | int | float | str:
    """A value TensorBoard's HPARAMS can hold: numbers and booleans as they are, None as ``"null"``, the rest
    (lists of an image size, ...) as their string."""
    if isinstance(value, (bool, int, float, str)):
        return value
    if value is None:
        return "null"
    return str(list(value) if isinstance(value, (list, tuple)) else value)


def log_image(writer: Any, tag: str, rgb: np.ndarray, step: int, quality: int = 90) -> None:
    """An (H, W, 3) uint8 image as a TensorBoard image summary, JPEG-encoded: a gallery of camera frames takes
    about 0.4 of its PNG bytes and a tenth of the time (``report.py --gallery`` writes lossless PNG files)."""
    from PIL import Image
    from tensorboard.compat.proto.summary_pb2 import Summary

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb, dtype=np.uint8)).save(buf, format="JPEG", quality=quality)
    image = Summary.Image(
        height=int(rgb.shape[0]), width=int(rgb.shape[1]), colorspace=3, encoded_image_string=buf.getvalue()
    )
    writer._get_file_writer().add_summary(Summary(value=[Summary.Value(tag=tag, image=image)]), step)  # noqa: SLF001


def write_projector(
    log_dir: Path, step: int, descriptors: Mapping[str, np.ndarray], metadata: Mapping[str, list], sprite: np.ndarray
) -> Path:
    """The embedding projector's files in ``log_dir/projector/<step>/``: one sprite shared by the heads, per head
    its (N, D) descriptors (``<head>.tsv``, 6 significant digits) and metadata (``<head>_metadata.tsv``, header
    :data:`METADATA_HEADER`); ``log_dir/projector_config.pbtxt`` lists them (embeddings ``<head>:<step>``,
    earlier steps kept). ``sprite``: (N, s, s, 3) uint8 cells, laid out row by row in a square grid."""
    from google.protobuf import text_format
    from PIL import Image
    from tensorboard.plugins.projector.projector_config_pb2 import ProjectorConfig

    sub = f"projector/{step:05d}"
    folder = log_dir / sub
    folder.mkdir(parents=True, exist_ok=True)
    n, s = sprite.shape[0], sprite.shape[1]
    side = max(1, int(np.ceil(np.sqrt(n))))
    grid = np.zeros((side * s, side * s, 3), dtype=np.uint8)
    for i in range(n):
        r, c = divmod(i, side)
        grid[r * s : (r + 1) * s, c * s : (c + 1) * s] = sprite[i]
    atomic_write(folder / "sprite.png", lambda f: Image.fromarray(grid).save(f, format="PNG"))
    config_path = log_dir / "projector_config.pbtxt"
    config = ProjectorConfig()
    if config_path.is_file():
        text_format.Parse(config_path.read_text(), config)
    names = {f"{head}:{step:05d}" for head in descriptors}
    kept = [e for e in config.embeddings if e.tensor_name not in names]
    del config.embeddings[:]
    config.embeddings.extend(kept)
    for head, mat in descriptors.items():
        atomic_write(folder / f"{head}.tsv", lambda f, m=mat: np.savetxt(f, m, fmt="%.6g", delimiter="\t"))
        rows = ["\t".join(METADATA_HEADER)] + ["\t".join(r) for r in metadata[head]]
        atomic_write(folder / f"{head}_metadata.tsv", lambda f, t="\n".join(rows) + "\n": f.write(t.encode()))
        e = config.embeddings.add()
        e.tensor_name, e.tensor_path = f"{head}:{step:05d}", f"{sub}/{head}.tsv"
        e.metadata_path = f"{sub}/{head}_metadata.tsv"
        e.sprite.image_path = f"{sub}/sprite.png"
        e.sprite.single_image_dim.extend([s, s])
    atomic_write(config_path, lambda f: f.write(text_format.MessageToString(config).encode()))
    return folder


def read_choices(path: str | Path, names: Sequence[str]) -> dict[str, str]:
    """The config-group options a run was composed of (``hydra.runtime.choices`` of its ``.hydra/hydra.yaml``),
    for ``names`` (absent ones as ``"null"``); an unreadable file gives ``"null"`` for each, with a warning."""
    try:
        doc = yaml.safe_load(Path(path).read_text()) or {}
        choices = ((doc.get("hydra") or {}).get("runtime") or {}).get("choices") or {}
    except (OSError, yaml.YAMLError) as e:
        log.warning("views: cannot read the config choices from %s (%s); HPARAMS shows them as null", path, e)
        choices = {}
    return {n: hparam_value(choices.get(n)) for n in names}


class TensorBoardViews(L.Callback):
    """HPARAMS row, retrieval galleries, failure map and embedding projector of a run (module docstring).

    Args:
        hparams: name -> value of the compared hyperparameters (plain values; lists become strings).
        choices: config groups whose chosen option is a hyperparameter too (``preset``, ``fusion``, ...).
        choices_file: the run's ``.hydra/hydra.yaml`` the choices are read from (at the start of training).
        gallery_every_n_epochs: draw the validation gallery after every N-th epoch (epochs N-1, 2N-1, ...);
            0 never.
        gallery_queries: queries per validation gallery; test_gallery_queries: per test gallery (0: none).
        failure_map: log ``maps/test``; projector: log the test descriptors to the projector.
        projector_max_elements: at most this many elements in the projector (a subset chosen by identity).
        sprite_px: side of a projector sprite cell in pixels.
    """

    def __init__(
        self,
        hparams: Mapping[str, Any] | None = None,
        choices: Sequence[str] = (),
        choices_file: str | None = None,
        gallery_every_n_epochs: int = 5,
        gallery_queries: int = 8,
        test_gallery_queries: int = 8,
        failure_map: bool = True,
        projector: bool = True,
        projector_max_elements: int = 2000,
        sprite_px: int = 32,
    ) -> None:
        for key, v in (
            ("gallery_every_n_epochs", gallery_every_n_epochs),
            ("gallery_queries", gallery_queries),
            ("test_gallery_queries", test_gallery_queries),
            ("projector_max_elements", projector_max_elements),
        ):
            if int(v) < 0:
                raise ValueError(f"callbacks.views.{key} must be >= 0, got {v}")
        if not 8 <= int(sprite_px) <= 128:
            raise ValueError(f"callbacks.views.sprite_px must lie in [8, 128], got {sprite_px}")
        self.hparams = {str(k): hparam_value(v) for k, v in (hparams or {}).items()}
        self.choices = [str(c) for c in choices]
        clash = sorted(set(self.choices) & set(self.hparams))
        if clash:
            raise ValueError(f"callbacks.views: {clash[0]} is both a choice and an hparams key")
        self.choices_file = choices_file
        self.every = int(gallery_every_n_epochs)
        self.gallery_queries, self.test_gallery_queries = int(gallery_queries), int(test_gallery_queries)
        self.failure_map, self.projector = bool(failure_map), bool(projector)
        self.projector_max_elements, self.sprite_px = int(projector_max_elements), int(sprite_px)
        self.hparams_written = False
        self._thumbs: ElementThumbnails | None = None

    # ------------------------------------------------------------------ state (a resumed run keeps its row)
    def state_dict(self) -> dict:
        return {"hparams_written": self.hparams_written}

    def load_state_dict(self, state: dict) -> None:
        self.hparams_written = bool(state.get("hparams_written", False))

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def writer(trainer: L.Trainer) -> Any | None:
        """The SummaryWriter of the run's TensorBoardLogger, or None (no logger, fast_dev_run's dummy)."""
        from lightning.pytorch.loggers import TensorBoardLogger

        for lg in trainer.loggers:
            if isinstance(lg, TensorBoardLogger):
                return lg.experiment
        return None

    def run_hparams(self) -> dict[str, bool | int | float | str]:
        """The values written to HPARAMS: the choices (from ``choices_file``) then ``hparams``."""
        chosen = (
            read_choices(self.choices_file, self.choices)
            if self.choices and self.choices_file
            else {c: "null" for c in self.choices}
        )
        return {**chosen, **self.hparams}

    def thumbnails(self, trainer: L.Trainer) -> ElementThumbnails:
        if self._thumbs is None:
            dm = trainer.datamodule
            self._thumbs = ElementThumbnails.from_files(dm.files, getattr(dm, "num_points", None))
        return self._thumbs

    def _due(self, trainer: L.Trainer) -> bool:
        return (
            self.every > 0
            and self.gallery_queries > 0
            and not trainer.sanity_checking
            and (trainer.current_epoch + 1) % self.every == 0
        )

    # ------------------------------------------------------------------ HPARAMS
    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        writer = self.writer(trainer)
        if self.hparams_written or writer is None or not trainer.is_global_zero:
            return
        from torch.utils.tensorboard.summary import hparams as hparams_summary

        values = self.run_hparams()
        experiment, start, _ = hparams_summary(values, {tag: 0.0 for tag in hparam_metric_tags()})
        fw = writer._get_file_writer()  # noqa: SLF001 - as Lightning's own TensorBoardLogger.log_hyperparams
        fw.add_summary(experiment)
        fw.add_summary(start)
        writer.flush()  # before a first checkpoint can say it was written
        self.hparams_written = True

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        writer = self.writer(trainer)
        if writer is None or not trainer.is_global_zero:
            return
        diagnostics = next((c for c in trainer.callbacks if isinstance(c, DominatingModalityDiagnostics)), None)
        doc = diagnostics.final() if diagnostics is not None else None
        if doc is not None and len(doc["final"]["gap"]) == len(BRANCHES):
            code = DOMINATING_CODE[doc["final"]["dominating"]]
            writer.add_scalar("diagnostics/dominating", code, trainer.global_step)
        from torch.utils.tensorboard.summary import hparams as hparams_summary

        _, _, end = hparams_summary(self.run_hparams(), {})
        writer._get_file_writer().add_summary(end)  # noqa: SLF001 - the session's status: finished
        writer.flush()

    # ------------------------------------------------------------------ validation galleries
    def on_validation_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        # every process: keeping the descriptors synchronises them
        if hasattr(pl_module, "keep_val_descriptors"):
            pl_module.keep_val_descriptors = self._due(trainer) and self.writer(trainer) is not None

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        kept = getattr(pl_module, "last_val_descriptors", None)
        if kept is None or not trainer.is_global_zero:
            return
        pl_module.last_val_descriptors = None
        descriptors, layout = kept
        t0 = time.perf_counter()
        n = self.log_gallery(trainer, "val", layout, descriptors, self.gallery_queries)
        seconds = time.perf_counter() - t0
        log.info(
            "views: validation gallery of epoch %d (%d queries) drawn in %.2f s", trainer.current_epoch, n, seconds
        )

    def log_gallery(
        self,
        trainer: L.Trainer,
        split: str,
        layout: EvalLayout,
        descriptors: Mapping[str, np.ndarray],
        n: int,
        retrievals: Mapping[str, Retrievals] | None = None,
    ) -> int:
        """Log ``gallery/<split>/qNN`` for ``n`` queries; returns how many were drawn."""
        writer = self.writer(trainer)
        if writer is None or n <= 0:
            return 0
        retr = retrievals or {h: compute_retrievals(layout, descriptors[h]) for h in HEADS if h in descriptors}
        if not retr or not len(next(iter(retr.values()))):
            return 0
        thumbs = self.thumbnails(trainer)
        queries = choose_queries(layout, retr, n)
        for i, q in enumerate(queries):
            panel = render_query(layout, retr, int(q), thumbs, title=f"{split}, epoch {trainer.current_epoch}")
            log_image(writer, f"gallery/{split}/q{i:02d}", panel.image, trainer.global_step)
        writer.flush()  # a run killed later keeps its galleries
        return len(queries)

    # ------------------------------------------------------------------ test: gallery, map, projector
    def on_test_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        writer = self.writer(trainer)
        descriptors = getattr(pl_module, "last_descriptors", None)
        layout = getattr(pl_module, "last_layout", None)
        if writer is None or not trainer.is_global_zero or not descriptors or layout is None:
            return
        t0 = time.perf_counter()
        retr = {h: compute_retrievals(layout, descriptors[h]) for h in HEADS if h in descriptors}
        self.log_gallery(trainer, "test", layout, descriptors, self.test_gallery_queries, retr)
        if self.failure_map and retr:
            import matplotlib.pyplot as plt

            name = getattr(trainer.datamodule, "name", "")
            fig = failure_map(layout, retr, title=f"test set: top-1 per query ({name})")
            log_image(writer, "maps/test", figure_rgb(fig), trainer.global_step)
            plt.close(fig)
        if self.projector and self.projector_max_elements > 0:
            self.log_projector(trainer, layout, descriptors, retr)
        writer.flush()
        log.info("views: test gallery, failure map and projector written in %.2f s", time.perf_counter() - t0)

    def log_projector(
        self,
        trainer: L.Trainer,
        layout: EvalLayout,
        descriptors: Mapping[str, np.ndarray],
        retrievals: Mapping[str, Retrievals],
    ) -> None:
        """Each head's descriptors of the shown elements (:func:`write_projector`, embedding ``<head>:<step>``)."""
        writer = self.writer(trainer)
        elements = projector_elements(layout, self.projector_max_elements)
        cells = sprite_cells(layout, elements, self.thumbnails(trainer), self.sprite_px)
        heads = [h for h in HEADS if h in descriptors]
        write_projector(
            Path(writer.get_logdir()),
            trainer.global_step,
            {h: np.asarray(descriptors[h])[elements] for h in heads},
            {h: projector_metadata(layout, retrievals.get(h), elements) for h in heads},
            cells,
        )
