# @package model.fusion
# concatenation followed by a fully connected layer
defaults:
  - concat
  - _self_
head: {_target_: minklocpp.models.fusion.FCHead, _partial_: true}
