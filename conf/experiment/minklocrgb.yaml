# @package _global_
# MinkLoc++ RGB only, k = 256 (Tab. IV, RGB)
defaults:
  - override /modality: image
