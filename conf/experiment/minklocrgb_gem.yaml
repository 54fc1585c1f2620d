# @package _global_
# RGB only with gem pooling (Tab. V)
defaults:
  - override /modality: image
  - override /image_pooling: gem
