# @package _global_
# The controlled dominating-modality experiment: Tab. III on the synthetic benchmark with the image
# shortcut (place-identifying murals in the training area only), in its own data folder.
#   python src/train.py -m --config-dir sweeps +sweep=loss_weights_shortcut
#   python src/report.py logs/train/multiruns/<date>
defaults:
  - override /preset: sweep
ablation:
  table: loss_weights
data:
  # its own name, so that report.py never pools these runs with the standard benchmark's
  name: synthetic_shortcut
  root: ${paths.data_dir}/synthetic_shortcut
  generator:
    image_shortcut: true
hydra:
  sweeper:
    params:
      experiment: minklocpp_alpha00_beta00,minklocpp_alpha02_beta00,minklocpp_alpha05_beta00,minklocpp_alpha08_beta00
      seed: 1,2
