# @package model.image.pooling
defaults:
  - /pooling/mac@_here_
