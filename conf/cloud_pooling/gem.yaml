# @package model.cloud.pooling
defaults:
  - /pooling/gem@_here_
