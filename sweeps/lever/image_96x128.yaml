# @package _global_
# Images at the stored 96x128 (instead of 48x64).
defaults:
  - default
  - _self_
lever:
  name: image_96x128
  changes: data.loader.train_image_transform.size=[96,128]
data:
  loader:
    train_image_transform:
      size: [96, 128]
