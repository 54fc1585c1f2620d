# @package _global_
# MinkLoc++ with add aggregation of the two descriptors (Tab. VI)
defaults:
  - override /modality: multimodal
  - override /fusion: add
