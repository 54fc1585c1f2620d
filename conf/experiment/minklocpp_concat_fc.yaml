# @package _global_
# MinkLoc++ with concat_fc aggregation of the two descriptors (Tab. VI)
defaults:
  - override /modality: multimodal
  - override /fusion: concat_fc
