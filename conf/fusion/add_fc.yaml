# @package model.fusion
# addition followed by a fully connected layer
defaults:
  - add
  - _self_
head: {_target_: minklocpp.models.fusion.FCHead, _partial_: true}
