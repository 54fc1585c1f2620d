# @package _global_
# Seeds 4-6 of claims_loss_weights (the fused loss alone, alpha = beta = 0, on the CPU default of round 2):
# with 3 seeds the dominating-modality diagnostic's train and val gaps were not resolved.
#   python src/train.py -m --config-dir sweeps +sweep=claims_loss_weights_more threads=1
defaults:
  - claims_loss_weights
  - _self_
hydra:
  sweeper:
    params:
      seed: 4,5,6
