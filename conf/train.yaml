# Training: `python src/train.py [group=option ...] [key=value ...]`.
# Every swappable part of the paper is a config group; see README for the list.
defaults:
  - _self_
  - paths: default
  - data: synthetic
  # training augmentation: authors | none
  - augment: authors
  - model: minklocpp
  # the sparse FPN of the cloud branch: minkloc (MinkLoc++) | minkloc3dv2
  - cloud_backbone: minkloc
  - cloud_block: eca
  # sparse convolutions: auto (the fastest that works here) | torch | fused_cpu | spconv
  - sparse_backend: auto
  - cloud_pooling: gem
  - image_pooling: gem
  - fusion: concat
  # in training, hide one modality from the fused descriptor: none | either | cloud | image (MinkLoc++v2)
  - modality_dropout: none
  - loss: multi_head
  - optimizer: adam
  - scheduler: multistep
  - trainer: default
  - callbacks: default
  # cpu (the embedded default, <= 10 min on 2 cores) | converged (a plateau, <= 60 min) | sweep | shortcut | paper
  - preset: cpu
  # after model, loss, optimizer, callbacks and preset: it sets their modality-specific values
  # (a single-modality model trains its own head: loss.alpha / loss.beta)
  - modality: multimodal
  - logger: tensorboard
  - experiment: null
  - hparams_search: null
  - debug: null
  # the log file waits until the run directory is claimed (conf/hydra/job_logging/minklocpp.yaml)
  - override hydra/job_logging: minklocpp

task_name: train
seed: 42
# torch intra-op threads: auto (the cores other processes leave free, at least one, measured at start and
# every 20 training batches: minklocpp/training/threads.py) | an int (fixed; bitwise reproducible) | null
# (torch's default, one per core: collapses when another process holds a core)
threads: auto
# resume: null | last (the newest unfinished run) | a .ckpt file in a run directory | a run directory
ckpt_path: null
# resuming runs the run's own config (.hydra/config.yaml): overrides that would change it are refused
# with a diff, unless this is true (the change is then recorded in <run>/resume_overrides.yaml)
resume_allow_overrides: false
# test the best checkpoint after training
test: true
# the value train.py returns (Optuna maximises it)
optimized_metric: val/ar1_best

module:
  _target_: minklocpp.training.module.PlaceRecognitionModule
  # learning rate per top-level submodule of the network (the image branch: 1e-4)
  lr_overrides:
    image: 1.0e-4
  primary: ${modality.primary}
  output_dir: ${paths.output_dir}
  dataset_name: ${data.name}
  # null: one forward/backward per batch; an int: the staged backward in chunks of this many elements
  # (same gradients, the activation memory of one chunk; training/staged_backward.py)
  batch_split_size: null

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: ${paths.log_dir}/${task_name}/multiruns/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  # Hydra's own files (.hydra/) are written by the task once its checks passed, and the log file only then
  # (hydra/job_logging: minklocpp): a refused launch leaves its directory as it was (minklocpp/tasks/launch.py)
  output_subdir: null
