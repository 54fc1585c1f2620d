# Training-free baselines, scored with the PointNetVLAD protocol like any trained model:
#   python src/baseline.py baseline=scan_context               # tuned on the validation set, scored on test
#   python src/baseline.py -m baseline=scan_context,bev_grid,tiny_image,hog,fused
#   python src/baseline.py data=oxford data.root=... baseline=scan_context
# Each run writes logs/baseline/runs/<date>/ with results.json and descriptors.npz; report.py shows the
# baselines beside the learned rows of every table.
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - modality: multimodal
  - baseline: scan_context
  # per-condition localisation (the paper's Tab. VII): eval/protocol=conditions
  - eval/protocol: null
  # same-direction and reverse revisits scored apart: eval/directions=split
  - eval/directions: null
  # the corruptions eval.corruptions may name (conf/eval/available/default.yaml)
  - eval/available: default
  # the log file waits until the run directory is claimed (conf/hydra/job_logging/minklocpp.yaml)
  - override hydra/job_logging: minklocpp

task_name: baseline
seed: 42
# torch intra-op threads: auto (the cores other processes leave free) | an int | null (torch's default)
threads: auto
# the evaluation set that is scored: test | val
eval_set: test
# pick the parameters on the validation set (baseline.grid) before scoring; false uses baseline.descriptor as is
tune: true

eval:
  # degraded queries against the clean database, as in eval.py (the queries' random draws keyed by
  # data.loader.seed and the submap, as there): the rotation table's baselines
  #   python src/baseline.py baseline=scan_context tune=false 'eval.corruptions=[yaw_30,yaw_90,yaw_180,yaw_random]'
  corruptions: []

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${baseline.name}
  job:
    chdir: false
  # Hydra's own files (.hydra/) are written by the task once its checks passed, and the log file only then
  # (hydra/job_logging: minklocpp): a refused launch leaves its directory as it was (minklocpp/tasks/launch.py)
  output_subdir: null
