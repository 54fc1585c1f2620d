# Adam with the paper's L2 regularisation (lambda = 1e-3)
defaults:
  - adam
  - _self_
weight_decay: 1.0e-3
