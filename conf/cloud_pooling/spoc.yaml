# @package model.cloud.pooling
defaults:
  - /pooling/spoc@_here_
