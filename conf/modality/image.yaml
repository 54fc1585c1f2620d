# @package _global_
# RGB only (MinkLocRGB): k=256; the authors train it with lr 1e-4
modality:
  name: image
  use_cloud: false
  use_image: true
  primary: image
model:
  image_dim: 256
  cloud: null
  fusion: null
loss:
  alpha: 0.0
  beta: 1.0
optimizer:
  lr: 1.0e-4
callbacks:
  batch_size:
    limit: 256
