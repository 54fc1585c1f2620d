# @package _global_
# Paper Tab. III: loss weights alpha in {0, 0.2, 0.5, 0.8}, beta = 0; active triplets per modality (train, val) and AR@1.
#   python src/train.py -m --config-dir sweeps +sweep=loss_weights
#   python src/report.py logs/train/multiruns/<date>
defaults:
  - override /preset: sweep
ablation:
  table: loss_weights
hydra:
  sweeper:
    params:
      experiment: minklocpp_alpha00_beta00,minklocpp_alpha02_beta00,minklocpp_alpha05_beta00,minklocpp_alpha08_beta00
      seed: 1,2
