"""The cost of the TensorBoard views (minklocpp/training/views.py) on the default synthetic benchmark: seconds
of one validation gallery (the work it adds to a drawn epoch: ranking every pair per head, drawing the
queries, encoding and writing them), of the test views (gallery, failure map, projector), and the bytes they
add to a run's ``tensorboard/`` folder at the default settings. Prints one JSON object.

Descriptors are place-like stand-ins (one code per 25 m cell of the route plus per-visit noise, 256 / 128 /
128-d like the default model), so the ranking finds right and wrong matches as a trained model does; the
pictures are the benchmark's own camera frames and submaps, read as the callback reads them.

    python benchmarks/tensorboard_views.py            # needs the synthetic benchmark (make run prepares it)
    python benchmarks/tensorboard_views.py --repeat 5
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from _suite import suite_config
from minklocpp.data.layout import EvalLayout
from minklocpp.tasks.common import build_datamodule
from minklocpp.training.views import TensorBoardViews

DIMS = {"fused": 256, "cloud": 128, "image": 128}


def place_like(layout: EvalLayout, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """(N, D) float32 per head: a code per 25 m cell of the element's position plus noise."""
    cells = np.floor(layout.position / 25.0).astype(np.int64)
    _, cell = np.unique(cells, axis=0, return_inverse=True)
    out = {}
    for head, dim in DIMS.items():
        codes = rng.standard_normal((int(cell.max()) + 1, dim)).astype(np.float32)
        out[head] = codes[cell.ravel()] + 0.6 * rng.standard_normal((len(layout), dim)).astype(np.float32)
    return out


def folder_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=12, help="epochs of the run the sizes are for (preset=cpu: 12)")
    args = ap.parse_args()
    cfg = suite_config("default")
    dm = build_datamodule(cfg)
    if not dm.benchmark.is_prepared():
        raise SystemExit("the synthetic benchmark is not prepared: run `python src/prepare.py` (or `make run`) first")
    dm.setup()
    views = TensorBoardViews(gallery_every_n_epochs=int(cfg.callbacks.views.gallery_every_n_epochs))
    rng = np.random.default_rng(0)
    out: dict = {"benchmark": "tensorboard_views", "gallery_every_n_epochs": views.every, "epochs": args.epochs}
    from torch.utils.tensorboard import SummaryWriter

    with tempfile.TemporaryDirectory() as tmp:
        writer = SummaryWriter(tmp)
        trainer = SimpleNamespace(loggers=[], datamodule=dm, current_epoch=0, global_step=0, is_global_zero=True)
        views.writer = lambda _trainer: writer  # the callback's writer, without a Trainer around it
        for split in ("val", "test"):
            layout = dm.layouts[split]
            desc = place_like(layout, rng)
            seconds = []
            for i in range(args.repeat):
                trainer.global_step = i
                t0 = time.perf_counter()
                views.log_gallery(trainer, split, layout, desc, views.gallery_queries)
                seconds.append(time.perf_counter() - t0)
            out[f"{split}_elements"] = len(layout)
            out[f"{split}_gallery_seconds"] = round(statistics.median(seconds), 3)
        writer.flush()
        per_gallery = folder_bytes(Path(tmp)) / (2 * args.repeat)
        module = SimpleNamespace(last_descriptors=desc, last_layout=layout)
        before = folder_bytes(Path(tmp))
        t0 = time.perf_counter()
        views.test_gallery_queries = 0  # the test gallery was timed above; here the map and the projector
        views.on_test_end(trainer, module)
        out["test_map_and_projector_seconds"] = round(time.perf_counter() - t0, 3)
        writer.close()
        after = folder_bytes(Path(tmp))
        projector = sum(folder_bytes(p) for p in Path(tmp).iterdir() if p.is_dir())
        galleries = sum(1 for e in range(args.epochs) if views.every and (e + 1) % views.every == 0) + 1
        out["bytes_per_gallery"] = int(per_gallery)
        out["bytes_map"] = int(after - before - projector)
        out["bytes_projector"] = int(projector)
        out["bytes_added_per_run"] = int(galleries * per_gallery + after - before)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
