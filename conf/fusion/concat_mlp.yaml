# @package model.fusion
# concatenation followed by a 2-layer MLP
defaults:
  - concat
  - _self_
head: {_target_: minklocpp.models.fusion.MLPHead, _partial_: true}
