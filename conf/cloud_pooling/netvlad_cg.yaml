# @package model.cloud.pooling
defaults:
  - /pooling/netvlad_cg@_here_
