# @package _global_
# The controlled dominating-modality experiment behind the claims table of the synthetic_shortcut
# benchmark (conf/preset/shortcut.yaml: place-identifying murals in the training area only, so the image
# branch can fit the training places by a cue that never appears at test time), 3 seeds: the fused loss
# alone (alpha = beta = 0), where the paper's diagnostic should name RGB as the dominating modality, and the
# paper's choice (alpha = 0.5, beta = 0), which the paper says helps when RGB dominates.
#   python src/train.py -m --config-dir sweeps +sweep=claims_shortcut threads=1
#   python src/report.py logs/train/multiruns/<date> --claims
defaults:
  - override /preset: shortcut
ablation:
  table: loss_weights
hydra:
  sweeper:
    params:
      loss.alpha: 0.0,0.5
      loss.beta: 0.0
      seed: 1,2,3
