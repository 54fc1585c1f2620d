# @package _global_
# RGB only (MinkLocRGB): k=256. Its learning rate is the image branch's, module.lr_overrides.image, as in the
# multimodal model (1e-4 in train.yaml, the authors' rate for RGB only; preset=cpu: 1e-3): every parameter of
# this model is in that group, so optimizer.lr governs none (tests/training/test_learning_rates.py)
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
callbacks:
  batch_size:
    limit: 256
