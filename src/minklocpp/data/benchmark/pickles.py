"""Tuples and evaluation sets that already exist (the authors' pickles), used as they are."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from minklocpp.data.benchmark.base import LIDAR2IMAGE, EvalSetFiles, PreparedFiles


@dataclass
class ExistingPickles:
    """Tuples and evaluation sets that already exist (e.g. the authors' MinkLoc++ / PointNetVLAD
    pickles), used as they are; ``prepare`` only checks that they are there.

    Args:
        root: the folder the pickles' relative cloud paths start from (``benchmark_datasets``).
        train_tuples, val_tuples: tuple pickles (either format) or None.
        test_database, test_query: the test evaluation pickles.
        val_database, val_query: a validation evaluation set, or None (no retrieval validation).
    """

    root: str
    test_database: str
    test_query: str
    train_tuples: str | None = None
    val_tuples: str | None = None
    val_database: str | None = None
    val_query: str | None = None
    image_root: str | None = None
    index_path: str | None = None
    image_pattern: str = "{run}/{timestamp}.png"

    def files(self) -> PreparedFiles:
        res = lambda p: str(Path(p).resolve()) if p else None  # noqa: E731
        sets = {"test": EvalSetFiles(res(self.test_database), res(self.test_query))}
        if self.val_database and self.val_query:
            sets["val"] = EvalSetFiles(res(self.val_database), res(self.val_query))
        index = self.index_path or (str(Path(self.image_root) / LIDAR2IMAGE) if self.image_root else None)
        return PreparedFiles(
            res(self.root),
            res(self.image_root),
            self.image_pattern,
            res(index),
            res(self.train_tuples),
            res(self.val_tuples),
            sets,
        )

    def _all(self) -> list[str]:
        f = self.files()
        paths = [f.train_tuples, f.val_tuples, f.lidar2image] + [
            p for ev in f.eval_sets.values() for p in (ev.database, ev.query)
        ]
        return [p for p in paths if p]

    def is_prepared(self) -> bool:
        return all(Path(p).is_file() for p in self._all())

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        missing = [p for p in self._all() if not Path(p).is_file()]
        if missing:
            raise FileNotFoundError(f"data.benchmark: these files do not exist: {missing}")
        return {"existing": self._all()}
