# @package _global_
# LiDAR + RGB: k=128 per branch, fused 256-d (MinkLoc++)
modality:
  name: multimodal
  use_cloud: true
  use_image: true
  # the descriptor that selects checkpoints and heads results tables
  primary: fused
model:
  cloud_dim: 128
  image_dim: 128
callbacks:
  batch_size:
    limit: 160
