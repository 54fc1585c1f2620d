# @package _global_
# MinkLoc++ (3D + RGB) at paper scale: 4096 points, 320x240 images, 60 epochs, batch 8 -> 160.
# Meant for a GPU:  python src/train.py experiment=minklocpp_paper trainer=gpu
defaults:
  - override /preset: paper
  - override /modality: multimodal
