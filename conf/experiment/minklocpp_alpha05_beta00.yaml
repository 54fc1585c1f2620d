# @package _global_
# MinkLoc++ with loss weights alpha = 0.5, beta = 0 (Tab. III)
defaults:
  - override /modality: multimodal
loss:
  alpha: 0.5
  beta: 0.0
