"""The sparse tensor: features on a shared, sorted coordinate set."""

from __future__ import annotations

import torch

from minklocpp.sparse.coordinates import CoordinateSet, KeyCodec


class SparseTensor:
    """Features ``F`` (N, C) on the voxels of a ``CoordinateSet`` (N rows, same order).

    Build one from a collated batch with ``SparseTensor.from_batch``; layers return new tensors that
    share (or derive) coordinate sets, so kernel maps cached on them are reused across layers.
    """

    __slots__ = ("F", "coordinates")

    def __init__(self, feats: torch.Tensor, coordinates: CoordinateSet) -> None:
        if feats.dim() != 2 or feats.shape[0] != len(coordinates):
            raise ValueError(f"features must be (N, C) with N = {len(coordinates)} voxels, got {tuple(feats.shape)}")
        self.F = feats
        self.coordinates = coordinates

    @classmethod
    def from_batch(cls, coords: torch.Tensor, feats: torch.Tensor, batch_size: int | None = None) -> SparseTensor:
        """A stride-1 sparse tensor from collated voxels.

        Args:
            coords: (M, 4) integer ``[batch, x, y, z]``, unique voxel indices (already quantised and
                de-duplicated per sample); any order.
            feats: (M, C) float features, row i belonging to ``coords[i]``.
            batch_size: number of samples B (defaults to ``max(batch) + 1``); samples without voxels
                are allowed.

        Rows are reordered: the result is sorted lexicographically by ``[batch, x, y, z]``, so
        ``.C``/``.F`` need not be in the input order (only per-voxel pairing is kept).
        """
        if coords.dim() != 2 or coords.shape[1] != 4:
            raise ValueError(f"coords must be (M, 4) [batch, x, y, z], got {tuple(coords.shape)}")
        if feats.dim() != 2 or feats.shape[0] != coords.shape[0]:
            raise ValueError(f"feats must be (M, C) with M = {coords.shape[0]}, got {tuple(feats.shape)}")
        if coords.dtype.is_floating_point or coords.dtype == torch.bool:
            raise TypeError(f"coords must be an integer tensor, got {coords.dtype}")
        coords = coords.to(torch.int64)
        if batch_size is None:
            batch_size = int(coords[:, 0].max()) + 1 if coords.shape[0] else 0
        if coords.shape[0] and (int(coords[:, 0].min()) < 0 or int(coords[:, 0].max()) >= batch_size):
            raise ValueError(f"batch indices must lie in [0, {batch_size})")
        codec = KeyCodec.covering(coords, batch_size)
        keys, order = torch.sort(codec.encode(coords))
        if keys.numel() > 1 and bool((keys[1:] == keys[:-1]).any()):
            raise ValueError("coords contain duplicate voxels; quantise and de-duplicate per sample first")
        coordinates = CoordinateSet(coords.index_select(0, order), 1, batch_size, keys=(keys, codec))
        return cls(feats.index_select(0, order), coordinates)

    @property
    def C(self) -> torch.Tensor:
        """(N, 4) int64 ``[batch, x, y, z]``; spatial coordinates are multiples of ``stride``."""
        return self.coordinates.coords

    @property
    def batch_index(self) -> torch.Tensor:
        """(N,) int64 sample index of every row."""
        return self.coordinates.batch_index

    @property
    def batch_size(self) -> int:
        return self.coordinates.batch_size

    @property
    def stride(self) -> int:
        """Tensor stride: 1 for the input voxels, doubled by every strided convolution."""
        return self.coordinates.stride

    @property
    def device(self) -> torch.device:
        return self.F.device

    @property
    def dtype(self) -> torch.dtype:
        return self.F.dtype

    def __len__(self) -> int:
        return int(self.F.shape[0])

    def __repr__(self) -> str:
        return (
            f"SparseTensor(n={len(self)}, channels={self.F.shape[1]}, stride={self.stride}, "
            f"batch_size={self.batch_size}, dtype={self.F.dtype}, device={self.F.device})"
        )

    def replace_feats(self, feats: torch.Tensor) -> SparseTensor:
        """A tensor with new (N, C') features on the same coordinates (and kernel-map cache)."""
        return SparseTensor(feats, self.coordinates)

    def __add__(self, other: SparseTensor) -> SparseTensor:
        """Element-wise sum of two tensors on the same coordinate set."""
        if not isinstance(other, SparseTensor):
            return NotImplemented
        if other.coordinates is not self.coordinates:
            raise ValueError("can only add sparse tensors that share one coordinate set")
        return SparseTensor(self.F + other.F, self.coordinates)
