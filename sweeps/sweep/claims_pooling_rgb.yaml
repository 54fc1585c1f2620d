# @package _global_
# Paper Tab. V, its RGB row, on the CPU default (preset=cpu, 12 epochs), 3 seeds: MAC, SPoC, NetVLAD,
# NetVLAD-CG. The GeM row is the RGB model of claims_modality (the same configuration).
#   python src/train.py -m --config-dir sweeps +sweep=claims_pooling_rgb threads=1
defaults:
  - override /preset: cpu
ablation:
  table: pooling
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
      experiment: minklocrgb_mac,minklocrgb_spoc,minklocrgb_netvlad,minklocrgb_netvlad_cg
