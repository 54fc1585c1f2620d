# @package _global_
# RGB only with spoc pooling (Tab. V)
defaults:
  - override /modality: image
  - override /image_pooling: spoc
