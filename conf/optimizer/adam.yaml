# Adam with L2 weight decay (the code: 1e-4; the paper: 1e-3, see optimizer=adam_paper)
_target_: torch.optim.Adam
_partial_: true
lr: 1.0e-3
weight_decay: 1.0e-4
# the multi-tensor update: the same numbers as the per-parameter loop (tests/training/test_train_step_equivalence.py),
# a third less time on CPU (torch's default picks it on GPUs only). fused=true would be faster still, but rounds differently
foreach: true
