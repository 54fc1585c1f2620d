"""MinkLoc++: LiDAR and monocular image fusion for place recognition, as an experiment suite."""

__version__ = "0.1.0"
