# @package _global_
# Learning rate 3e-3 for every parameter group (instead of 1e-3).
defaults:
  - default
  - _self_
lever:
  name: lr_3e-3
  changes: optimizer.lr=3e-3 module.lr_overrides.image=3e-3
optimizer:
  lr: 3.0e-3
module:
  lr_overrides:
    image: 3.0e-3
