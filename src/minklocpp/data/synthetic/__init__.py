"""Synthetic multimodal benchmark: a procedural town scanned by a pushbroom LiDAR and filmed by a
forward camera over several traversals, written in the PointNetVLAD / MinkLoc++ Oxford layout.

Entry point: :class:`SyntheticTownGenerator` (a dataclass config; ``generate(root, image_root)``).
"""

from minklocpp.data.synthetic.camera import CameraConfig
from minklocpp.data.synthetic.conditions import CONDITIONS, Condition
from minklocpp.data.synthetic.generator import (
    DEFAULT_TEST_REGIONS,
    DEFAULT_VAL_REGIONS,
    EVAL_CSV,
    EVAL_FOLDER,
    MANIFEST,
    TRAIN_CSV,
    TRAIN_FOLDER,
    SyntheticTownGenerator,
)
from minklocpp.data.synthetic.lidar import LidarConfig
from minklocpp.data.synthetic.regions import in_boxes
from minklocpp.data.synthetic.town import TownConfig
from minklocpp.data.synthetic.trajectory import TrajectoryConfig

__all__ = [
    "CONDITIONS",
    "CameraConfig",
    "Condition",
    "DEFAULT_TEST_REGIONS",
    "DEFAULT_VAL_REGIONS",
    "EVAL_CSV",
    "EVAL_FOLDER",
    "LidarConfig",
    "MANIFEST",
    "SyntheticTownGenerator",
    "TRAIN_CSV",
    "TRAIN_FOLDER",
    "TownConfig",
    "TrajectoryConfig",
    "in_boxes",
]
