# @package _global_
# MinkLoc++: 3D + RGB, concatenation, L = 0.5 L_F + 0.5 L_PC (the paper's model; Tab. I/IV, RGB + 3D)
defaults:
  - override /modality: multimodal
  - override /fusion: concat
loss:
  alpha: 0.5
  beta: 0.0
