# Data preparation and validation: src/prepare.py, src/validate.py
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - modality: multimodal

task_name: prepare
seed: 42
# rebuild even if the prepared files are up to date
force: false

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
