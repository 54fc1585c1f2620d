task_name: train
seed: 3
threads: 1
ckpt_path: null
resume_allow_overrides: false
test: true
optimized_metric: val/ar1_best
module:
  _target_: minklocpp.training.module.PlaceRecognitionModule
  lr_overrides:
    image: 0.001
  primary: ${modality.primary}
  output_dir: ${paths.output_dir}
  dataset_name: ${data.name}
  batch_split_size: null
paths:
  root_dir: ${oc.env:MINKLOCPP_ROOT,.}
  data_dir: ${oc.env:MINKLOCPP_DATA,${paths.root_dir}/data}
  log_dir: ${oc.env:MINKLOCPP_LOGS,${paths.root_dir}/logs}
  output_dir: ${hydra:runtime.output_dir}
data:
  loader:
    _target_: minklocpp.data.datamodule.PlaceRecognitionDataModule
    use_cloud: ${modality.use_cloud}
    use_image: ${modality.use_image}
    num_points: 4096
    max_points: 1024
    quantization_step: 0.02
    quantizer: null
    batch_size: 16
    positives_per_place: 2
    val_batch_size: 64
    eval_batch_size: 32
    num_workers: 0
    pin_memory: false
    cache_mb: 512
    seed: ${seed}
    skip_bad: false
    prepare_if_missing: true
    cloud_augment:
      _target_: minklocpp.data.transforms.ComposeCloud
      _convert_: partial
      transforms:
        jitter:
          _target_: minklocpp.data.transforms.JitterPoints
          sigma: 0.001
          clip: 0.002
        remove_points:
          _target_: minklocpp.data.transforms.RemoveRandomPoints
          r_min: 0.0
          r_max: 0.1
        translate:
          _target_: minklocpp.data.transforms.RandomTranslation
          max_delta: 0.01
        remove_block:
          _target_: minklocpp.data.transforms.RemoveRandomBlock
          p: 0.4
          scale:
          - 0.02
          - 0.33
          ratio:
          - 0.3
          - 3.3
    batch_augment:
      _target_: minklocpp.data.transforms.ComposeCloud
      _convert_: partial
      transforms:
        rotate:
          _target_: minklocpp.data.transforms.RandomRotationZ
          max_deg: 5.0
        flip:
          _target_: minklocpp.data.transforms.RandomFlip
          p_x: 0.25
          p_y: 0.25
    val_batch_augment: ${.batch_augment}
    train_image_transform:
      _target_: minklocpp.data.transforms.ImageTransform
      size:
      - 48
      - 64
      color_jitter:
      - 0.2
      - 0.2
      - 0.2
      - 0.1
      erasing_p: 0.5
      erasing_scale:
      - 0.1
      - 0.4
    eval_image_transform:
      _target_: minklocpp.data.transforms.ImageTransform
      size: ${..train_image_transform.size}
    train_image_choices: 20
    train_image_window_s: 0.65
  name: synthetic
  root: ${paths.data_dir}/synthetic
  image_root: ${.root}/images4lidar
  generator:
    _target_: minklocpp.data.synthetic.SyntheticTownGenerator
    seed: 2014
    conditions:
    - day
    - overcast
    - night
    - rain
    - snow
    num_points: 4096
    image_shortcut: false
    shortcut_margin_m: 15.0
    workers: 2
    camera:
      image_size:
      - 96
      - 128
    test_regions: null
    val_regions: null
  benchmark:
    _target_: minklocpp.data.benchmark.SyntheticBenchmark
    generator: ${..generator}
    benchmark:
      _target_: minklocpp.data.benchmark.PNVBenchmark
      root: ${data.root}
      image_root: ${data.image_root}
      index_path: ${data.root}/lidar2image_ndx.pickle
      location: oxford
      train_runs: null
      eval_runs: null
      positive_radius: 10.0
      negative_radius: 50.0
      eval_radius: 25.0
      num_images: 20
model:
  _target_: minklocpp.models.minklocpp.MinkLocPP
  cloud_dim: 128
  image_dim: 256
  normalize_descriptors: false
  cloud: null
  image:
    _target_: minklocpp.models.encoders.ImageEncoder
    feature_size: ${model.image_dim}
    weights: null
    channels_last: true
    normalize: false
    pooling:
      _target_: minklocpp.models.pooling.GeM
      p: 3.0
      eps: 1.0e-06
      trainable: true
  fusion: null
  modality_dropout: null
loss:
  _target_: minklocpp.losses.triplet.MultiHeadTripletLoss
  alpha: 0.0
  beta: 1.0
  margin: 0.2
  swap: true
optimizer:
  _target_: torch.optim.Adam
  _partial_: true
  lr: 0.0001
  weight_decay: 0.0001
scheduler:
  _target_: torch.optim.lr_scheduler.MultiStepLR
  _partial_: true
  milestones:
  - 40
  gamma: 0.1
trainer:
  _target_: lightning.Trainer
  default_root_dir: ${paths.output_dir}
  accelerator: auto
  devices: 1
  max_epochs: 72
  precision: 32-true
  reload_dataloaders_every_n_epochs: 1
  use_distributed_sampler: false
  num_sanity_val_steps: 0
  check_val_every_n_epoch: 1
  log_every_n_steps: 10
  deterministic: false
  enable_progress_bar: true
  enable_model_summary: true
callbacks:
  checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    monitor: val/ar1
    mode: max
    save_top_k: 1
    save_last: false
    filename: epoch{epoch:03d}-val_ar1_{val/ar1:.2f}
    auto_insert_metric_name: false
  last_checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    dirpath: ${paths.output_dir}/checkpoints
    filename: last
    monitor: null
    save_top_k: 1
    every_n_epochs: 1
    enable_version_counter: false
  batch_size:
    _target_: minklocpp.training.callbacks.DynamicBatchSize
    threshold: 0.7
    rate: 1.4
    limit: 256
  lr_monitor:
    _target_: lightning.pytorch.callbacks.LearningRateMonitor
    logging_interval: epoch
  diagnostics:
    _target_: minklocpp.training.diagnostics.DominatingModalityDiagnostics
    output_dir: ${paths.output_dir}
    tolerance: 0.05
  history:
    _target_: minklocpp.training.history.EpochHistory
    output_dir: ${paths.output_dir}
  views:
    _target_: minklocpp.training.views.TensorBoardViews
    _convert_: all
    choices_file: ${paths.output_dir}/.hydra/hydra.yaml
    choices:
    - preset
    - experiment
    - data
    - modality
    - cloud_backbone
    - cloud_pooling
    - image_pooling
    - fusion
    - modality_dropout
    - loss
    hparams:
      alpha: ${oc.select:loss.alpha,null}
      beta: ${oc.select:loss.beta,null}
      points: ${data.loader.num_points}
      max_points: ${data.loader.max_points}
      voxel: ${data.loader.quantization_step}
      image_size: ${data.loader.train_image_transform.size}
      lr: ${optimizer.lr}
      lr_image: ${oc.select:module.lr_overrides.image,null}
      batch_size: ${data.loader.batch_size}
      epochs: ${trainer.max_epochs}
      seed: ${seed}
    gallery_every_n_epochs: 5
    gallery_queries: 8
    test_gallery_queries: 8
    failure_map: true
    projector: true
    projector_max_elements: 2000
    sprite_px: 32
modality:
  name: image
  use_cloud: false
  use_image: true
  primary: image
logger:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${paths.output_dir}
  name: tensorboard
  version: ''
  default_hp_metric: false
ablation:
  table: modality_converged
