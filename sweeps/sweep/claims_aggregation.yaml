# @package _global_
# Paper Tab. VI on the CPU default (preset=cpu, 12 epochs), 3 seeds: concatenation + FC, + MLP, and addition
# (plain, + FC, + MLP) of the two descriptors, on the RGB + 3D model (alpha = 0.5, beta = 0). The plain-concatenation row is the
# RGB + 3D model of claims_modality (the same configuration; report.py shares it when the setups match).
#   python src/train.py -m --config-dir sweeps +sweep=claims_aggregation threads=1
defaults:
  - override /preset: cpu
ablation:
  table: aggregation
trainer:
  enable_progress_bar: false
# the CPU default when these runs were trained (round 2 of the learning study): 1024 points per submap
data:
  loader:
    max_points: 1024
hydra:
  sweeper:
    params:
      seed: 1,2,3
      experiment: minklocpp
      fusion: concat_fc,concat_mlp,add,add_fc,add_mlp
