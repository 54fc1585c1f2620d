# @package _global_
# MinkLoc++ with concat aggregation of the two descriptors (Tab. VI)
defaults:
  - override /modality: multimodal
  - override /fusion: concat
