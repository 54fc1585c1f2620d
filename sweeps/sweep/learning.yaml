# @package _global_
# The learning study (docs/learning.md): the CPU default against one lever changed at a time (sweeps/lever/).
#   python src/train.py -m --config-dir sweeps +sweep=learning hydra/launcher=parallel_cpu threads=1
#   python scripts/learning_curves.py logs/train/multiruns/<date> --out docs/figures/learning_curves.png
ablation:
  table: learning
hydra:
  sweeper:
    params:
      +lever: default,image_window,points_4096,lr_3e-3
      seed: 1
