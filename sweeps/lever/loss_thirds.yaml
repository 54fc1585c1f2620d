# @package _global_
# Every head with its own loss: alpha = beta = 1/3 (L = L_F/3 + L_PC/3 + L_RGB/3; the authors' code had
# weights .3/.3/.3 before its final 0.5/0.5/0) instead of alpha = 0.5, beta = 0 (the image branch then
# learns only through the fused descriptor).
defaults:
  - default
  - _self_
lever:
  name: loss_thirds
  changes: loss.alpha=0.333 loss.beta=0.333
loss:
  alpha: 0.333
  beta: 0.333
