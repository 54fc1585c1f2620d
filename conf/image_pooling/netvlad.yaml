# @package model.image.pooling
defaults:
  - /pooling/netvlad@_here_
