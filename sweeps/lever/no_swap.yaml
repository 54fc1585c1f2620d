# @package _global_
# Triplet loss without the distance swap (the authors' code uses swap=True).
lever:
  name: no_swap
  changes: loss.swap=false
data:
  loader:
    train_image_window_s: null
loss:
  swap: false
