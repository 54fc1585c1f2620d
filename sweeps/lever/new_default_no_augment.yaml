# @package _global_
# The new default's levers (image window, alpha = beta = 1/3, cloud LR 3e-3) and no augmentation.
defaults:
  - window_thirds_cloud_lr
  - _self_
lever:
  name: new_default_no_augment
  changes: window_thirds_cloud_lr + no augmentation (as no_augment)
data:
  loader:
    cloud_augment: null
    batch_augment: null
    train_image_transform:
      color_jitter: null
      erasing_p: 0.0
