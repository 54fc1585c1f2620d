# Data preparation and validation: src/prepare.py, src/validate.py
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - modality: multimodal
  # the log file waits until the run directory is claimed (conf/hydra/job_logging/minklocpp.yaml)
  - override hydra/job_logging: minklocpp

task_name: prepare
seed: 42
# rebuild even if the prepared files are up to date
force: false

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  # Hydra's own files (.hydra/) are written by the task once its checks passed, and the log file only then
  # (hydra/job_logging: minklocpp): a refused launch leaves its directory as it was (minklocpp/tasks/launch.py)
  output_subdir: null
