"""The embedded default benchmark: the synthetic town generator, then the PointNetVLAD preparation."""

from __future__ import annotations

from dataclasses import dataclass

from minklocpp.data.benchmark.base import PreparedFiles
from minklocpp.data.benchmark.pnv import PNVBenchmark


@dataclass
class SyntheticBenchmark:
    """The embedded default: the synthetic town generator, then the same PointNetVLAD preparation.

    ``generator`` is a :class:`minklocpp.data.synthetic.SyntheticTownGenerator`; its manifest
    ``synthetic.json`` (written last) tells whether a complete dataset for this config exists.
    """

    generator: object
    benchmark: PNVBenchmark

    def __post_init__(self) -> None:
        self.benchmark.generated = True
        # the held-out squares are the generator's (no mural is painted near them); the benchmark is
        # prepared with them unless it is given squares of its own
        if not self.benchmark.test_regions:
            regions = self.generator.regions()
            self.benchmark.test_regions, self.benchmark.val_regions = regions["test_regions"], regions["val_regions"]

    def files(self) -> PreparedFiles:
        return self.benchmark.files()

    def _generated(self) -> bool:
        return bool(self.generator.is_complete(self.benchmark.root, self.benchmark.image_root))

    def is_prepared(self) -> bool:
        return self._generated() and self.benchmark.is_prepared()

    def prepare(self, force: bool = False, progress: bool = True) -> dict:
        """Generate the dataset if this config's is not there (``force`` regenerates), then prepare it."""
        summary = {}
        if force or not self._generated():
            try:
                summary["generated"] = self.generator.generate(
                    self.benchmark.root, self.benchmark.image_root, progress=progress, overwrite=force
                )
            except FileExistsError as e:
                raise FileExistsError(
                    f"{e}. Regenerate with `python src/prepare.py data=synthetic force=true` (same overrides) or set "
                    "data.root to another folder"
                ) from None
            force = True
        summary["prepared"] = self.benchmark.prepare(force=force, progress=progress)
        return summary
