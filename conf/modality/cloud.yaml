# @package _global_
# LiDAR only (MinkLoc++ 3D): k=256 for a fair comparison with the 256-d fused descriptor
modality:
  name: cloud
  use_cloud: true
  use_image: false
  primary: cloud
model:
  cloud_dim: 256
  image: null
  fusion: null
# the whole loss on the cloud head
loss:
  alpha: 1.0
  beta: 0.0
callbacks:
  batch_size:
    limit: 256
