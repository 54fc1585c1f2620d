"""Training-free place descriptors, the floor every learned result is judged against."""

from minklocpp.baselines.base import Baseline, l2_rank
from minklocpp.baselines.cloud import BEVGrid, ScanContext
from minklocpp.baselines.fused import DistanceFusion
from minklocpp.baselines.image import HOG, TinyImage

__all__ = ["BEVGrid", "Baseline", "DistanceFusion", "HOG", "ScanContext", "TinyImage", "l2_rank"]
