# Build a place index from a dataset with a trained model:
#   python src/index.py ckpt_path=<run dir | checkpoint> [data=...] [index=hnsw] [index_set=test] [out=<dir>]
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - modality: multimodal
  - index: exact
  - debug: null
  # the log file waits until the run directory is claimed (conf/hydra/job_logging/minklocpp.yaml)
  - override hydra/job_logging: minklocpp

task_name: index
seed: 42
# torch intra-op threads: auto (the cores other processes leave free) | an int | null (torch's default)
threads: auto
ckpt_path: ???
# the evaluation set whose database elements (all runs) form the index: test | val
index_set: test
out: ${paths.log_dir}/index/${data.name}_${index_set}

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  # Hydra's own files (.hydra/) are written by the task once its checks passed, and the log file only then
  # (hydra/job_logging: minklocpp): a refused launch leaves its directory as it was (minklocpp/tasks/launch.py)
  output_subdir: null
