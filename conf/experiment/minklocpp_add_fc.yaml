# @package _global_
# MinkLoc++ with add_fc aggregation of the two descriptors (Tab. VI)
defaults:
  - override /modality: multimodal
  - override /fusion: add_fc
