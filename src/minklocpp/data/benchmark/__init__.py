"""The benchmark kinds, one module each, behind one contract (:mod:`.base`: :class:`PreparedFiles`, the
:class:`Benchmark` protocol, the manifest's name). Configs name the kinds by this package (``_target_:
minklocpp.data.benchmark.PNVBenchmark``), as the run directories written before the split do.

* :mod:`.pnv`: :class:`PNVBenchmark`, the PointNetVLAD ``benchmark_datasets`` layout (Oxford RobotCar).
* :mod:`.synthetic`: :class:`SyntheticBenchmark`, the generated town, prepared as a PNV benchmark.
* :mod:`.pickles`: :class:`ExistingPickles`, the authors' tuples and evaluation sets as they are.
* :mod:`.kitti`: :class:`KittiBenchmark`, KITTI Odometry, evaluation only (readers, split and preparation:
  :mod:`minklocpp.data.kitti`).
* :mod:`.custom`: :class:`CustomBenchmark`, your own scans, poses and images (readers, submaps, splits and
  the staging folder: :mod:`minklocpp.data.custom`).
"""

from minklocpp.data.benchmark.base import Benchmark, EvalSetFiles, PreparedFiles, SourceFileError
from minklocpp.data.benchmark.custom import CustomBenchmark, ImageSource
from minklocpp.data.benchmark.kitti import KittiBenchmark
from minklocpp.data.benchmark.pickles import ExistingPickles
from minklocpp.data.benchmark.pnv import PNVBenchmark
from minklocpp.data.benchmark.synthetic import SyntheticBenchmark

__all__ = [
    "Benchmark",
    "CustomBenchmark",
    "EvalSetFiles",
    "ExistingPickles",
    "ImageSource",
    "KittiBenchmark",
    "PNVBenchmark",
    "PreparedFiles",
    "SourceFileError",
    "SyntheticBenchmark",
]
