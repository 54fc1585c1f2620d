# @package data.loader
# The augmentations of the authors' code (aug_mode=1); set any entry to null to switch it off.
# The authors apply the batch transform to the validation tuples too (val_batch_augment).
cloud_augment:
  _target_: minklocpp.data.transforms.ComposeCloud
  _convert_: partial
  transforms:
    jitter: {_target_: minklocpp.data.transforms.JitterPoints, sigma: 0.001, clip: 0.002}
    remove_points: {_target_: minklocpp.data.transforms.RemoveRandomPoints, r_min: 0.0, r_max: 0.1}
    translate: {_target_: minklocpp.data.transforms.RandomTranslation, max_delta: 0.01}
    remove_block: {_target_: minklocpp.data.transforms.RemoveRandomBlock, p: 0.4, scale: [0.02, 0.33], ratio: [0.3, 3.3]}
# one draw for the whole batch
batch_augment:
  _target_: minklocpp.data.transforms.ComposeCloud
  _convert_: partial
  transforms:
    rotate: {_target_: minklocpp.data.transforms.RandomRotationZ, max_deg: 5.0}
    flip: {_target_: minklocpp.data.transforms.RandomFlip, p_x: 0.25, p_y: 0.25}
train_image_transform:
  color_jitter: [0.2, 0.2, 0.2, 0.1]
  erasing_p: 0.5
  erasing_scale: [0.1, 0.4]
