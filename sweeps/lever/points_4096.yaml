# @package _global_
# All 4096 points of a submap at the paper's voxel size 0.01 (instead of 1024 at 0.02).
defaults:
  - default
  - _self_
lever:
  name: points_4096
  changes: data.loader.max_points=null data.loader.quantization_step=0.01
data:
  loader:
    max_points: null
    quantization_step: 0.01
