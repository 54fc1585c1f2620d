"""The MinkLoc batch sampler: batches of positive pairs, regenerated every epoch, resizable.

Each batch is filled two elements at a time, an anchor and one of its positives, so every element
has at least one positive in its batch and the other pairs provide negatives. The batch size can
be changed between epochs (dynamic batch sizing). Under DDP every rank generates the same batches
and takes every ``world_size``-th one, so ranks get disjoint, equally many batches.
"""

from __future__ import annotations

import random
from typing import Iterator, Sequence

import numpy as np
from torch.utils.data import Sampler


class _Pool:
    """A set of ints with O(1) random choice and removal (swap with the last element)."""

    def __init__(self, items: Sequence[int]) -> None:
        self.items = list(items)
        self.where = {x: i for i, x in enumerate(self.items)}

    def __len__(self) -> int:
        return len(self.items)

    def __contains__(self, x: int) -> bool:
        return x in self.where

    def remove(self, x: int) -> None:
        i = self.where.pop(x)
        last = self.items.pop()
        if i < len(self.items):
            self.items[i] = last
            self.where[last] = i

    def pop_random(self, rng: random.Random) -> int:
        x = self.items[rng.randrange(len(self.items))]
        self.remove(x)
        return x


def generate_pair_batches(positives: Sequence[np.ndarray], batch_size: int, rng: random.Random) -> list[list[int]]:
    """One epoch of batches (the authors' ``BatchSampler.generate_batches`` with k=2).

    Args:
        positives: per element, the ids of its positives.
        batch_size: flush a batch once it holds at least this many elements (forced >= 4).

    Returns:
        Lists of element ids, each of even length >= 4; the last partial batch is kept if it
        holds at least 2 pairs. Elements without positives are never used.
    """
    batch_size = max(int(batch_size), 4)
    pool = _Pool(range(len(positives)))
    batches: list[list[int]] = []
    current: list[int] = []
    while True:
        if len(current) >= batch_size or len(pool) == 0:
            if len(current) >= 4:
                batches.append(current)
                current = []
            if len(pool) == 0:
                break
        anchor = pool.pop_random(rng)
        pos = positives[anchor]
        if len(pos) == 0:
            continue
        unused = [int(p) for p in pos if int(p) in pool]
        if unused:
            partner = rng.choice(unused)
            pool.remove(partner)
        else:
            partner = int(rng.choice(list(pos)))
        current += [anchor, partner]
    return batches


class PairBatchSampler(Sampler[list[int]]):
    """Yields the batches of :func:`generate_pair_batches` for the current epoch.

    Args:
        positives: per element, its positive ids.
        batch_size: current batch size (mutable: set ``sampler.batch_size`` between epochs).
        seed: batches depend only on (seed, epoch, batch_size), so a resumed run sees the same ones.
        fixed_epoch: if given, always use this epoch's batches (validation: the same batches every epoch).
        rank, world_size: DDP shard.
    """

    def __init__(
        self,
        positives: Sequence[np.ndarray],
        batch_size: int,
        seed: int = 0,
        fixed_epoch: int | None = None,
        rank: int = 0,
        world_size: int = 1,
    ) -> None:
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world_size {world_size}")
        self.positives = positives
        self.batch_size = int(batch_size)
        self.seed = int(seed)
        self.fixed_epoch = fixed_epoch
        self.rank, self.world_size = rank, world_size
        self.epoch = 0
        self._cache: tuple[tuple[int, int], list[list[int]]] | None = None

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def batches(self) -> list[list[int]]:
        """This rank's batches for the current epoch."""
        epoch = self.epoch if self.fixed_epoch is None else self.fixed_epoch
        key = (epoch, self.batch_size)
        if self._cache is None or self._cache[0] != key:
            rng = random.Random(self.seed * 1_000_003 + epoch)
            all_batches = generate_pair_batches(self.positives, self.batch_size, rng)
            n = len(all_batches) // self.world_size
            self._cache = (key, all_batches[self.rank :: self.world_size][:n])
        return self._cache[1]

    def __iter__(self) -> Iterator[list[int]]:
        return iter(self.batches())

    def __len__(self) -> int:
        return len(self.batches())
