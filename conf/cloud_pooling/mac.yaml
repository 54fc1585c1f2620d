# @package model.cloud.pooling
defaults:
  - /pooling/mac@_here_
