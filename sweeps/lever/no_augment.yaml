# @package _global_
# No cloud augmentation (jitter, point removal, translation, block removal, batch rotation/flip) and no
# image augmentation (colour jitter, random erasing) in training.
defaults:
  - default
  - _self_
lever:
  name: no_augment
  changes: data.loader.cloud_augment=null data.loader.batch_augment=null data.loader.train_image_transform.color_jitter=null data.loader.train_image_transform.erasing_p=0
data:
  loader:
    cloud_augment: null
    batch_augment: null
    train_image_transform:
      color_jitter: null
      erasing_p: 0.0
