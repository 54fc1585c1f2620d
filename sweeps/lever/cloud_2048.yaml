# @package _global_
# The new CPU default (preset=cpu) with 2048 points per submap instead of 1024 (voxel 0.02): is the cloud
# head's shortfall at 12 epochs a matter of input density?
lever:
  name: cloud_2048
  changes: preset=cpu data.loader.max_points=2048
data:
  loader:
    max_points: 2048
