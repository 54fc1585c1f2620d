"""A database of place descriptors on disk: faiss indexes (exact by default, approximate by
config) plus the metadata needed to localise a query (positions, runs, files) and to refuse an index
that was built by another model.

On disk (``<dir>/``): ``meta.json`` (model fingerprint, descriptor sizes, index types, loader
settings, counts), ``elements.npz`` (positions, run names, relative paths), and ``<name>.faiss`` per
descriptor (fused, cloud, image), and the suite's marker ``minklocpp_artefact.json``. A save writes a
folder beside it and swaps it in, so nothing is ever half-written, and it replaces only a place index the
suite wrote (:func:`minklocpp.io.write_artefact_folder`).
"""

from __future__ import annotations

import abc
import json
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import faiss
import numpy as np

from minklocpp.data.formats import DataFormatError
from minklocpp.data.input_pipeline import InputPipeline
from minklocpp.io import write_artefact_folder

FORMAT_VERSION = 1
# the key of meta.json that holds the input pipeline (InputPipeline.to_dict) queries are fed through
PIPELINE_KEY = "pipeline"
# the artefact kind of an index folder (its minklocpp_artefact.json)
INDEX_KIND = "place index"


class IndexMismatchError(ValueError):
    """The index does not belong to the model (or descriptor size) it is used with."""


class IndexType(abc.ABC):
    """How the vectors of one descriptor are indexed; subclasses build a faiss index."""

    @abc.abstractmethod
    def build(self, vectors: np.ndarray) -> faiss.Index:
        """(N, D) float32 -> a faiss index holding them (ids 0..N-1)."""

    def describe(self) -> dict:
        return {"type": type(self).__name__, **{k: v for k, v in vars(self).items() if not k.startswith("_")}}


@dataclass
class ExactIndex(IndexType):
    """Exhaustive L2 search (faiss IndexFlatL2): the protocol's retrieval."""

    def build(self, vectors: np.ndarray) -> faiss.Index:
        index = faiss.IndexFlatL2(vectors.shape[1])
        index.add(vectors)
        return index


@dataclass
class IVFIndex(IndexType):
    """Inverted file with ``nlist`` k-means cells, ``nprobe`` visited per query (faiss IndexIVFFlat).
    ``nlist`` is capped at N / 39 so that k-means has enough points per cell."""

    nlist: int = 1024
    nprobe: int = 16

    def build(self, vectors: np.ndarray) -> faiss.Index:
        nlist = max(1, min(self.nlist, vectors.shape[0] // 39))
        quantizer = faiss.IndexFlatL2(vectors.shape[1])
        index = faiss.IndexIVFFlat(quantizer, vectors.shape[1], nlist, faiss.METRIC_L2)
        index.train(vectors)
        index.add(vectors)
        index.nprobe = min(self.nprobe, nlist)
        return index


@dataclass
class HNSWIndex(IndexType):
    """Hierarchical navigable small-world graph (faiss IndexHNSWFlat)."""

    m: int = 32
    ef_construction: int = 80
    ef_search: int = 64

    def build(self, vectors: np.ndarray) -> faiss.Index:
        index = faiss.IndexHNSWFlat(vectors.shape[1], self.m)
        index.hnsw.efConstruction = self.ef_construction
        index.add(vectors)
        index.hnsw.efSearch = self.ef_search
        return index


@dataclass
class PlaceIndex:
    """Descriptors of database places with their positions, searchable per descriptor name.

    Attributes:
        vectors: name -> (N, D) float32 descriptors (kept for exact re-checks and rebuilding).
        positions: (N, 2) float64 [northing, easting].
        runs: (N,) run names; rel_paths: (N,) submap files relative to the dataset root.
        meta: model fingerprint, descriptor sizes, the input pipeline (:data:`PIPELINE_KEY`), index types, dataset.
        origin: where it was read from (``<dir>/meta.json``), for messages.
    """

    vectors: dict[str, np.ndarray]
    positions: np.ndarray
    runs: np.ndarray
    rel_paths: np.ndarray
    meta: dict = field(default_factory=dict)
    indexes: dict[str, faiss.Index] = field(default_factory=dict, repr=False)
    origin: str = field(default="the place index", repr=False, compare=False)

    @classmethod
    def build(
        cls,
        vectors: dict[str, np.ndarray],
        positions: np.ndarray,
        runs,
        rel_paths,
        index_type: IndexType | None = None,
        meta: dict | None = None,
    ) -> "PlaceIndex":
        """Index every descriptor of ``vectors`` (name -> (N, D)) with ``index_type`` (exact by default)."""
        index_type = index_type or ExactIndex()
        n = int(np.asarray(positions).shape[0])
        if n == 0:
            raise ValueError("cannot build a place index from an empty database (0 elements)")
        vecs = {}
        for name, v in vectors.items():
            v = np.ascontiguousarray(v, dtype=np.float32)
            if v.ndim != 2 or v.shape[0] != n:
                raise ValueError(f"descriptors '{name}' have shape {v.shape}, expected ({n}, D)")
            if not np.isfinite(v).all():
                raise ValueError(f"descriptors '{name}' contain NaN or inf")
            vecs[name] = v
        meta = dict(meta or {})
        meta.update(
            {
                "format_version": FORMAT_VERSION,
                "count": n,
                "dims": {k: int(v.shape[1]) for k, v in vecs.items()},
                "index_type": index_type.describe(),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
            }
        )
        idx = cls(
            vecs,
            np.asarray(positions, dtype=np.float64),
            np.asarray(runs).astype(str),
            np.asarray(rel_paths).astype(str),
            meta,
        )
        idx.indexes = {k: index_type.build(v) for k, v in vecs.items()}
        return idx

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @property
    def pipeline(self) -> InputPipeline:
        """The input pipeline of the model that built the index: queries go through it (ValueError naming
        ``meta.json`` and the key if it is absent or invalid)."""
        if PIPELINE_KEY not in self.meta:
            raise DataFormatError(
                f"{self.origin}: no '{PIPELINE_KEY}' (the input pipeline of the index's model); "
                "rebuild the index with src/index.py"
            )
        return InputPipeline.from_dict(self.meta[PIPELINE_KEY], f"{self.origin}: {PIPELINE_KEY}")

    def search(self, name: str, queries: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
        """(Q, D) queries -> (distances (Q, k) Euclidean, indices (Q, k)) among the database."""
        if name not in self.indexes:
            raise KeyError(f"this index has no '{name}' descriptors (it has {sorted(self.indexes)})")
        q = np.ascontiguousarray(np.atleast_2d(queries), dtype=np.float32)
        d = self.meta["dims"][name]
        if q.shape[1] != d:
            raise IndexMismatchError(f"query '{name}' descriptors have size {q.shape[1]}, the index holds size {d}")
        dist2, ids = self.indexes[name].search(q, min(k, len(self)))
        return np.sqrt(np.maximum(dist2, 0.0)), ids

    # ------------------------------------------------------------------ persistence
    def save(self, directory: str | os.PathLike) -> Path:
        """Write to ``directory``: a new or empty folder, or a place index the suite wrote there, which is
        replaced as a whole (:func:`minklocpp.io.write_artefact_folder`: the files go to a folder beside it,
        swapped in once complete). Anything else there (user files, a training run) is refused with
        :class:`minklocpp.io.OutputFolderError` before anything is written."""

        def fill(tmp: Path) -> None:
            for name, index in self.indexes.items():
                faiss.write_index(index, str(tmp / f"{name}.faiss"))
            np.savez(
                tmp / "elements.npz",
                positions=self.positions,
                runs=self.runs,
                rel_paths=self.rel_paths,
                **{f"vectors_{k}": v for k, v in self.vectors.items()},
            )
            (tmp / "meta.json").write_text(json.dumps(self.meta, indent=2))

        return write_artefact_folder(directory, INDEX_KIND, FORMAT_VERSION, fill, option="out")

    @classmethod
    def load(
        cls,
        directory: str | os.PathLike,
        expect_fingerprint: str | None = None,
        expect_dims: dict[str, int] | None = None,
    ) -> "PlaceIndex":
        """Read an index; refuse it (IndexMismatchError) if it was built by another model or for other descriptor
        sizes."""
        d = Path(directory)
        meta_path = d / "meta.json"
        if not meta_path.is_file():
            raise DataFormatError(f"{d}: not a place index (no meta.json)")
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as e:
            raise DataFormatError(f"{meta_path}: unreadable ({e})") from e
        if meta.get("format_version") != FORMAT_VERSION:
            raise DataFormatError(
                f"{meta_path}: index format {meta.get('format_version')}, this version reads {FORMAT_VERSION}"
            )
        if PIPELINE_KEY in meta:  # checked on load: a ValueError naming meta.json and the key
            InputPipeline.from_dict(meta[PIPELINE_KEY], f"{meta_path}: {PIPELINE_KEY}")
        if expect_fingerprint is not None and meta.get("model_fingerprint") != expect_fingerprint:
            raise IndexMismatchError(
                f"{d} was built by another model (fingerprint {str(meta.get('model_fingerprint'))[:12]}…, "
                f"this model {expect_fingerprint[:12]}…); rebuild it with src/index.py"
            )
        if expect_dims is not None:
            for name, dim in expect_dims.items():
                if name in meta["dims"] and meta["dims"][name] != dim:
                    raise IndexMismatchError(
                        f"{d}: '{name}' descriptors have size {meta['dims'][name]} in the index, the model gives {dim}"
                    )
        with np.load(d / "elements.npz", allow_pickle=False) as z:  # data only: an object array is refused
            vecs = {k[len("vectors_") :]: z[k] for k in z.files if k.startswith("vectors_")}
            idx = cls(vecs, z["positions"], z["runs"], z["rel_paths"], meta, origin=str(meta_path))
        for name in vecs:
            path = d / f"{name}.faiss"
            if not path.is_file():
                raise DataFormatError(f"{path}: missing")
            try:
                idx.indexes[name] = faiss.read_index(str(path))
            except RuntimeError as e:  # FAISS reports a damaged file as a RuntimeError with its C++ trace
                why = re.sub(r"^Error in .*? at \S+:\d+: ", "", (str(e).strip().splitlines() or [""])[0])
                detail = f": {why[:200]}" if why else ""
                raise DataFormatError(
                    f"{path}: not a readable FAISS index (damaged or truncated{detail}); "
                    "rebuild the index with src/index.py"
                ) from e
            if idx.indexes[name].ntotal != len(idx):
                raise DataFormatError(f"{path}: holds {idx.indexes[name].ntotal} vectors, meta.json says {len(idx)}")
        return idx
