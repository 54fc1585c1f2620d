# @package _global_
# Third round of the learning study (docs/learning.md): the remaining levers, each alone from the pre-study default.
#   python src/train.py -m --config-dir sweeps +sweep=learning3 threads=1
ablation:
  table: learning
hydra:
  sweeper:
    params:
      +lever: loss_thirds,no_augment,no_swap,batch_threshold_0.9,image_96x128
      seed: 1
