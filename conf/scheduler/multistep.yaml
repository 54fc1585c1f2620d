# x0.1 at the milestone epochs, stepped once per epoch (the code: 60 epochs, milestone 40)
_target_: torch.optim.lr_scheduler.MultiStepLR
_partial_: true
milestones: [40]
gamma: 0.1
