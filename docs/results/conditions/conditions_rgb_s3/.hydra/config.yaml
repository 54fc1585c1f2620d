task_name: eval
seed: 42
threads: 1
ckpt_path: logs/plans/modality_converged/rgb_s3
eval_set: test
data:
  loader:
    test_set: ${eval_set}
    _target_: minklocpp.data.datamodule.PlaceRecognitionDataModule
    use_cloud: ${modality.use_cloud}
    use_image: ${modality.use_image}
    num_points: 4096
    max_points: null
    quantization_step: 0.01
    quantizer: null
    batch_size: 8
    positives_per_place: 2
    val_batch_size: 160
    eval_batch_size: 32
    num_workers: 0
    pin_memory: false
    cache_mb: 512
    seed: ${seed}
    skip_bad: false
    prepare_if_missing: true
    cloud_augment: null
    batch_augment: null
    val_batch_augment: ${.batch_augment}
    train_image_transform:
      _target_: minklocpp.data.transforms.ImageTransform
      size: null
      color_jitter: null
      erasing_p: 0.0
      erasing_scale:
      - 0.1
      - 0.4
    eval_image_transform:
      _target_: minklocpp.data.transforms.ImageTransform
      size: ${..train_image_transform.size}
    train_image_choices: 20
    train_image_window_s: null
  name: synthetic_seasons
  root: ${paths.data_dir}/synthetic_seasons
  image_root: ${.root}/images4lidar
  generator:
    _target_: minklocpp.data.synthetic.SyntheticTownGenerator
    seed: 2014
    conditions:
    - overcast
    - dawn
    - dusk
    - overcast
    - rain
    - snow
    - day
    - night_headlights
    - night_rain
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
    reference_run: 0
    reference_spacing_m: 2.0
    write_poses: true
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
eval:
  corruptions: []
  sets: []
  loop_closure:
    enabled: false
    revisit_radius: 3.0
    exclusion_s: 30.0
    false_radius: null
    times: ${oc.select:data.element_times,null}
  protocol:
    labels:
      _target_: minklocpp.data.conditions.GeneratedConditions
      root: ${data.root}
      reference: null
    poses:
      _target_: minklocpp.data.conditions.PoseFiles
      root: ${data.root}
    _target_: minklocpp.evaluation.conditions.ConditionsProtocol
    distance_m: 5.0
    angle_deg: 10.0
    recall_radius_m: 25.0
    night:
    - night
    - night_headlights
    - night_rain
    place_m: 20.0
  available:
    image_missing:
      _target_: minklocpp.evaluation.corruptions.ImageMissing
    image_black:
      _target_: minklocpp.evaluation.corruptions.ImageBlack
    image_dark:
      _target_: minklocpp.evaluation.corruptions.ImageDark
      factor: 0.25
      gamma: 1.5
      noise: 4.0
    image_noise:
      _target_: minklocpp.evaluation.corruptions.ImageNoise
      sigma: 25.0
    image_blur:
      _target_: minklocpp.evaluation.corruptions.ImageBlur
      radius: 2.0
    cloud_missing:
      _target_: minklocpp.evaluation.corruptions.CloudMissing
    point_dropout_25:
      _target_: minklocpp.evaluation.corruptions.PointDropout
      rate: 0.25
    point_dropout_50:
      _target_: minklocpp.evaluation.corruptions.PointDropout
      rate: 0.5
    point_dropout_75:
      _target_: minklocpp.evaluation.corruptions.PointDropout
      rate: 0.75
    point_noise:
      _target_: minklocpp.evaluation.corruptions.PointNoise
      sigma: 0.01
    occluding_block:
      _target_: minklocpp.evaluation.corruptions.OccludingBlock
      area: 0.2
    yaw_30:
      _target_: minklocpp.evaluation.corruptions.YawRotation
      angle_deg: 30.0
    yaw_90:
      _target_: minklocpp.evaluation.corruptions.YawRotation
      angle_deg: 90.0
    yaw_180:
      _target_: minklocpp.evaluation.corruptions.YawRotation
      angle_deg: 180.0
    yaw_random:
      _target_: minklocpp.evaluation.corruptions.YawRotation
      angle_deg: null
paths:
  root_dir: ${oc.env:MINKLOCPP_ROOT,.}
  data_dir: ${oc.env:MINKLOCPP_DATA,${paths.root_dir}/data}
  log_dir: ${oc.env:MINKLOCPP_LOGS,${paths.root_dir}/logs}
  output_dir: ${hydra:runtime.output_dir}
modality:
  name: multimodal
  use_cloud: true
  use_image: true
  primary: fused
model:
  cloud_dim: 128
  image_dim: 128
callbacks:
  batch_size:
    limit: 160
trainer:
  _target_: lightning.Trainer
  default_root_dir: ${paths.output_dir}
  accelerator: auto
  devices: 1
  max_epochs: 60
  precision: 32-true
  reload_dataloaders_every_n_epochs: 1
  use_distributed_sampler: false
  num_sanity_val_steps: 0
  check_val_every_n_epoch: 1
  log_every_n_steps: 10
  deterministic: false
  enable_progress_bar: true
  enable_model_summary: true
logger:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${paths.output_dir}
  name: tensorboard
  version: ''
  default_hp_metric: false
