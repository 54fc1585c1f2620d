"""The MinkLoc batch sampler: batches of positive pairs, regenerated every epoch, resizable.

Each batch is filled two elements at a time, an anchor and one of its positives, so every element
has at least one positive in its batch and the other pairs provide negatives. The batch size can
be changed between epochs (dynamic batch sizing). Under DDP every rank generates the same batches
and takes every ``world_size``-th one, so ranks get disjoint, equally many batches.

``per_place`` > 2 fills a batch ``per_place`` elements of one place at a time (`generate_place_batches`):
an anchor and ``per_place - 1`` of its positives, mutual positives first, so that a ranking loss that keeps
the k closest positives per anchor (MinkLoc3Dv2's truncated Smooth-AP, k = 4) has more than one to rank. With
pairs (``per_place=2``, the authors' MinkLoc++ and MinkLoc3Dv2 samplers) an element meets its other positives
only by chance: 1.9 per anchor in batches of 128 of the synthetic benchmark's 1014 training tuples.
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


def generate_place_batches(
    positives: Sequence[np.ndarray], batch_size: int, rng: random.Random, per_place: int
) -> list[list[int]]:
    """One epoch of batches of places: groups of ``per_place`` elements, an anchor and its positives.

    Per group: a random unused anchor with positives, then its unused positives in random order, each taken
    when it is a positive of every member so far (a clique: every member has ``per_place - 1`` positives in
    the group), then, while the group is short, its other unused positives, then its used positives not
    already in the batch. No element is twice in a batch.

    Args:
        positives: per element, the ids of its positives (a symmetric relation: the tuples' radius).
        batch_size: flush a batch once it holds at least this many elements (forced >= 2 * per_place).
        per_place: elements per group, >= 2.

    Returns:
        Lists of distinct element ids, each at least ``batch_size`` long (a group may overshoot it by up to
        ``per_place - 1``) except the epoch's last, which is kept if it holds at least ``2 * per_place``
        elements; elements without positives are never used.
    """
    per_place = int(per_place)
    if per_place < 2:
        raise ValueError(f"per_place must be >= 2, got {per_place}")
    batch_size = max(int(batch_size), 2 * per_place)
    sets = [set(int(p) for p in pos) for pos in positives]
    pool = _Pool(range(len(positives)))
    batches: list[list[int]] = []
    current: list[int] = []
    in_batch: set[int] = set()
    while True:
        if len(current) >= batch_size or len(pool) == 0:
            if len(current) >= 2 * per_place:
                batches.append(current)
                current, in_batch = [], set()
            if len(pool) == 0:
                break
        anchor = pool.pop_random(rng)
        if not sets[anchor]:
            continue
        group = [anchor]
        unused = [int(p) for p in positives[anchor] if int(p) in pool]
        rng.shuffle(unused)
        rest = []
        for p in unused:
            if len(group) < per_place and all(p in sets[m] for m in group[1:]):
                group.append(p)
                pool.remove(p)
            else:
                rest.append(p)
        for p in rest[: per_place - len(group)]:
            group.append(p)
            pool.remove(p)
        if len(group) < per_place:
            used = [
                int(p)
                for p in positives[anchor]
                if int(p) not in pool and int(p) not in in_batch and int(p) not in group
            ]
            group += rng.sample(used, min(len(used), per_place - len(group)))
        current += group
        in_batch.update(group)
    return batches


def positives_per_anchor(batches: Sequence[Sequence[int]], positives: Sequence[np.ndarray]) -> float:
    """The mean number of an element's positives in its own batch, over every element of every batch."""
    sets = [set(int(p) for p in pos) for pos in positives]
    counts = [sum(1 for o in b if o != x and o in sets[x]) for b in batches for x in b]
    return float(np.mean(counts)) if counts else 0.0


class PairBatchSampler(Sampler[list[int]]):
    """Yields the batches of :func:`generate_pair_batches` (``per_place=2``) or :func:`generate_place_batches`
    for the current epoch.

    Args:
        positives: per element, its positive ids.
        batch_size: current batch size (mutable: set ``sampler.batch_size`` between epochs).
        seed: batches depend only on (seed, epoch, batch_size), so a resumed run sees the same ones.
        fixed_epoch: if given, always use this epoch's batches (validation: the same batches every epoch).
        rank, world_size: DDP shard.
        per_place: elements of one place per group (2: pairs, the authors' sampler; more: an anchor and
            ``per_place - 1`` of its positives).
    """

    def __init__(
        self,
        positives: Sequence[np.ndarray],
        batch_size: int,
        seed: int = 0,
        fixed_epoch: int | None = None,
        rank: int = 0,
        world_size: int = 1,
        per_place: int = 2,
    ) -> None:
        if not 0 <= rank < world_size:
            raise ValueError(f"rank {rank} outside world_size {world_size}")
        if int(per_place) < 2:
            raise ValueError(f"data.loader.positives_per_place must be >= 2, got {per_place}")
        self.per_place = int(per_place)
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
            if self.per_place == 2:  # the authors' pairs, batch for batch as before the option existed
                all_batches = generate_pair_batches(self.positives, self.batch_size, rng)
            else:
                all_batches = generate_place_batches(self.positives, self.batch_size, rng, self.per_place)
            n = len(all_batches) // self.world_size
            self._cache = (key, all_batches[self.rank :: self.world_size][:n])
        return self._cache[1]

    def __iter__(self) -> Iterator[list[int]]:
        return iter(self.batches())

    def __len__(self) -> int:
        return len(self.batches())
