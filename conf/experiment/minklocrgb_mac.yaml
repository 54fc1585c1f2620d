# @package _global_
# RGB only with mac pooling (Tab. V)
defaults:
  - override /modality: image
  - override /image_pooling: mac
