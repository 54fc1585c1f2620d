"""The refined protocol of PointNetVLAD (Uy & Lee 2018, Table 3; MinkLoc3D Table 3): training on
Oxford and the three in-house datasets (``training_queries_refine.pickle``), evaluation on Oxford and on
each in-house set (business, residential, university), all from the public PointNetVLAD pickles, used
as they are (only read; nothing is built).

Layout (the ``benchmark_datasets`` folder of PointNetVLAD)::

    oxford/<run>/pointcloud_20m_10overlap/<ts>.bin, pointcloud_locations_20m_10overlap.csv
    inhouse_datasets/<set>_run<k>/pointcloud_25m_25/<ts>.bin, pointcloud_centroids_25.csv
    training_queries_refine.pickle                       tuples (PointNetVLAD dict format)
    <set>_evaluation_database.pickle, <set>_evaluation_query.pickle   for oxford, business, residential, university

The in-house sets have no images: the refined protocol is LiDAR only (``modality=cloud``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

REFINED_SETS = ("oxford", "business", "residential", "university")


def _default_sets() -> dict[str, list[str]]:
    return {s: [f"{s}_evaluation_database.pickle", f"{s}_evaluation_query.pickle"] for s in REFINED_SETS}


@dataclass
class RefinedPickles:
    """Training tuples and one evaluation set per dataset, read as they are.

    Args:
        root: the folder the pickles' cloud paths are relative to (``benchmark_datasets``).
        train_tuples: the refined training tuples (relative paths are relative to ``root``).
        sets: evaluation-set name -> [database pickle, query pickle] (relative to ``root``).
        test: which of ``sets`` is the ``test`` set (``eval_set=test``); every set is also its own
            name (``eval_set=business``, ``eval.sets=[oxford,business,residential,university]``).
        val_tuples: optional validation tuples; val_set: optional name in ``sets`` used as ``val``.
    """

    root: str
    train_tuples: str | None = "training_queries_refine.pickle"
    sets: Mapping[str, Sequence[str]] = field(default_factory=_default_sets)
    test: str = "oxford"
    val_tuples: str | None = None
    val_set: str | None = None

    def __post_init__(self) -> None:
        self.sets = {str(k): [str(p) for p in v] for k, v in dict(self.sets).items()}
        for k, v in self.sets.items():
            if len(v) != 2:
                raise ValueError(f"data.benchmark.sets.{k}: expected [database pickle, query pickle], got {v}")
        for key, name in (("test", self.test), ("val_set", self.val_set)):
            if name is not None and name not in self.sets:
                raise ValueError(
                    f"data.benchmark.{key}: '{name}' is not one of data.benchmark.sets {sorted(self.sets)}"
                )

    def _path(self, p: str | None) -> str | None:
        return str((Path(self.root) / p).resolve()) if p else None

    def files(self):  # -> PreparedFiles
        from minklocpp.data.benchmark import EvalSetFiles, PreparedFiles

        sets = {name: EvalSetFiles(self._path(db), self._path(q)) for name, (db, q) in self.sets.items()}
        sets["test"] = sets[self.test]
        if self.val_set:
            sets["val"] = sets[self.val_set]
        return PreparedFiles(
            str(Path(self.root).resolve()),
            None,
            "{run}/{timestamp}.png",
            None,
            self._path(self.train_tuples),
            self._path(self.val_tuples),
            sets,
        )

    def _all(self) -> list[str]:
        f = self.files()
        return [
            p
            for p in [f.train_tuples, f.val_tuples]
            + [x for ev in f.eval_sets.values() for x in (ev.database, ev.query)]
            if p
        ]

    def is_prepared(self) -> bool:
        return all(Path(p).is_file() for p in self._all())

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        missing = sorted({p for p in self._all() if not Path(p).is_file()})
        if missing:
            raise FileNotFoundError(f"data.benchmark: these PointNetVLAD pickles do not exist: {missing}")
        return {"existing": sorted(set(self._all()))}
