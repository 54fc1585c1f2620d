# @package _global_
# Paper Tab. V: SPoC, MAC, GeM, NetVLAD, NetVLAD-CG for each single modality; AR@1. Each row is a modality and
# its branch's pooling (two choices: conf/experiment/minklocrgb_<pooling>, minkloc3d_<pooling>).
#   python src/train.py -m --config-dir sweeps +sweep=pooling
#   python src/report.py logs/train/multiruns/<date>
defaults:
  - override /preset: sweep
ablation:
  table: pooling
hydra:
  sweeper:
    params:
      experiment: minklocrgb_spoc,minklocrgb_mac,minklocrgb_gem,minklocrgb_netvlad,minklocrgb_netvlad_cg,minkloc3d_spoc,minkloc3d_mac,minkloc3d_gem,minkloc3d_netvlad,minkloc3d_netvlad_cg
      seed: 1,2
