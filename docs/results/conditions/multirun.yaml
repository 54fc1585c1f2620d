hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: logs/baseline/multiruns/seasons_conditions
    subdir: ${hydra.job.num}_${baseline.name}
  launcher:
    _target_: hydra._internal.core_plugins.basic_launcher.BasicLauncher
  sweeper:
    _target_: hydra._internal.core_plugins.basic_sweeper.BasicSweeper
    max_batch_size: null
    params: null
  help:
    app_name: ${hydra.job.name}
    header: '${hydra.help.app_name} is powered by Hydra.

      '
    footer: 'Powered by Hydra (https://hydra.cc)

      Use --hydra-help to view Hydra specific help

      '
    template: '${hydra.help.header}

      == Configuration groups ==

      Compose your configuration from those groups (group=option)


      $APP_CONFIG_GROUPS


      == Config ==

      Override anything in the config (foo.bar=value)


      $CONFIG


      ${hydra.help.footer}

      '
  hydra_help:
    template: 'Hydra (${hydra.runtime.version})

      See https://hydra.cc for more info.


      == Flags ==

      $FLAGS_HELP


      == Configuration groups ==

      Compose your configuration from those groups (For example, append hydra/job_logging=disabled
      to command line)


      $HYDRA_CONFIG_GROUPS


      Use ''--cfg hydra'' to Show the Hydra config.

      '
    hydra_help: ???
  hydra_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][HYDRA] %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
    root:
      level: INFO
      handlers:
      - console
    loggers:
      logging_example:
        level: DEBUG
    disable_existing_loggers: false
  job_logging:
    version: 1
    formatters:
      simple:
        format: '[%(asctime)s][%(name)s][%(levelname)s] - %(message)s'
    handlers:
      console:
        class: logging.StreamHandler
        formatter: simple
        stream: ext://sys.stdout
      file:
        class: minklocpp.tasks.launch.RunLogHandler
        formatter: simple
        filename: ${hydra.runtime.output_dir}/${hydra.job.name}.log
    root:
      level: INFO
      handlers:
      - console
      - file
    disable_existing_loggers: false
  env: {}
  mode: MULTIRUN
  searchpath: []
  callbacks: {}
  output_subdir: null
  overrides:
    hydra:
    - hydra.sweep.dir=logs/baseline/multiruns/seasons_conditions
    - hydra.mode=MULTIRUN
    task:
    - baseline=hog,tiny_image,bev_grid,scan_context,fused
    - data=synthetic_seasons
    - eval/protocol=conditions
    - tune=false
    - threads=1
  job:
    name: baseline
    chdir: false
    override_dirname: baseline=hog,tiny_image,bev_grid,scan_context,fused,data=synthetic_seasons,eval/protocol=conditions,threads=1,tune=false
    id: ???
    num: ???
    config_name: baseline
    env_set: {}
    env_copy: []
    config:
      override_dirname:
        kv_sep: '='
        item_sep: ','
        exclude_keys: []
  runtime:
    version: 1.3.8
    version_base: '1.3'
    cwd: /work/main
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/main/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: ???
    choices:
      eval/protocol: conditions
      eval/protocol/poses: generated
      eval/protocol/labels: generated
      baseline: scan_context
      modality: multimodal
      data: synthetic_seasons
      data/loader: default
      paths: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: minklocpp
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
task_name: baseline
seed: 42
threads: 1
eval_set: test
tune: false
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
baseline:
  name: scan_context
  descriptor:
    _target_: minklocpp.baselines.ScanContext
    rings: 20
    sectors: 60
    max_radius: 1.0
    num_candidates: 10
  grid:
    rings:
    - 10
    - 20
    - 40
    sectors:
    - 30
    - 60
    - 120
    max_radius:
    - 0.8
    - 1.0
    - 1.4
    num_candidates:
    - 10
    - 25
eval:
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
