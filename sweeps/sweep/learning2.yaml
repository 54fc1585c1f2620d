# @package _global_
# Second round of the learning study (docs/learning.md): levers found in the first round, combined.
#   python src/train.py -m --config-dir sweeps +sweep=learning2 threads=1
ablation:
  table: learning
hydra:
  sweeper:
    params:
      +lever: window_thirds,window_thirds_cloud_lr
      seed: 1
