# Jobs of a multirun as SLURM jobs, one GPU each (submitit):
#   python src/train.py -m --config-dir sweeps +sweep=aggregation preset=paper trainer=gpu \
#     hydra/launcher=slurm_gpu hydra.launcher.partition=<partition>
defaults:
  - submitit_slurm
timeout_min: 720
nodes: 1
tasks_per_node: 1
gpus_per_node: 1
cpus_per_task: 8
mem_gb: 48
partition: null
