# @package model.image.pooling
defaults:
  - /pooling/netvlad_cg@_here_
