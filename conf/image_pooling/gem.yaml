# @package model.image.pooling
defaults:
  - /pooling/gem@_here_
