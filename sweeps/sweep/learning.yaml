# @package _global_
# The learning study (docs/learning.md): the CPU default against one lever changed at a time (sweeps/lever/).
#   python src/train.py -m --config-dir sweeps +sweep=learning hydra/launcher=parallel_cpu threads=1
#   python src/report.py logs/train/multiruns/<date> --plots docs/figures     (table and learning curves)
ablation:
  table: learning
hydra:
  sweeper:
    params:
      +lever: default,image_window,points_4096,lr_3e-3,loss_thirds,image_96x128,batch_threshold_0.9,no_augment,no_swap
      seed: 1
