# @package _global_
# Triplet loss without the distance swap (the authors' code uses swap=True).
defaults:
  - default
  - _self_
lever:
  name: no_swap
  changes: loss.swap=false
loss:
  swap: false
