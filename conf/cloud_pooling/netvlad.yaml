# @package model.cloud.pooling
defaults:
  - /pooling/netvlad@_here_
