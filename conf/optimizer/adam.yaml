# Adam with L2 weight decay (the code: 1e-4; the paper: 1e-3, see optimizer=adam_paper)
_target_: torch.optim.Adam
_partial_: true
lr: 1.0e-3
weight_decay: 1.0e-4
