# @package _global_
# MinkLoc++ with add_mlp aggregation of the two descriptors (Tab. VI)
defaults:
  - override /modality: multimodal
  - override /fusion: add_mlp
