# @package _global_
# Paper Tab. IV: RGB only, 3D only (k = 256 each) and RGB + 3D; AR@1% and AR@1.
#   python src/train.py -m --config-dir sweeps +sweep=modality
#   python src/report.py logs/train/multiruns/<date>
defaults:
  - override /preset: sweep
ablation:
  table: modality
hydra:
  sweeper:
    params:
      experiment: minklocrgb,minkloc3d,minklocpp
      seed: 1,2
