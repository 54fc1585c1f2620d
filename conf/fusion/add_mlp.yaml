# @package model.fusion
# addition followed by a 2-layer MLP
defaults:
  - add
  - _self_
head: {_target_: minklocpp.models.fusion.MLPHead, _partial_: true}
