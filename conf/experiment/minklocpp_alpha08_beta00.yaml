# @package _global_
# MinkLoc++ with loss weights alpha = 0.8, beta = 0 (Tab. III)
defaults:
  - override /modality: multimodal
loss:
  alpha: 0.8
  beta: 0.0
