# @package model.image.pooling
defaults:
  - /pooling/spoc@_here_
