# @package data.loader
# No training augmentation: no cloud jitter, point or block removal, translation, batch rotation or flip,
# no image colour jitter or random erasing. At the 12 epochs of the CPU default it learns faster
# (docs/learning.md: fused AR@1 67.5 -> 80.3).
cloud_augment: null
batch_augment: null
train_image_transform:
  color_jitter: null
  erasing_p: 0.0
