# @package _global_
# The batch grows (x1.4) when fewer than 90 % of the triplets are active (instead of 70 %).
defaults:
  - default
  - _self_
lever:
  name: batch_threshold_0.9
  changes: callbacks.batch_size.threshold=0.9
callbacks:
  batch_size:
    threshold: 0.9
