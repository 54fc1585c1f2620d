hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: logs/train/multiruns/optuna
    subdir: ${hydra.job.num}
  launcher:
    _target_: hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher
    n_jobs: 2
    backend: null
    prefer: processes
    require: null
    verbose: 0
    timeout: null
    pre_dispatch: 2*n_jobs
    batch_size: auto
    temp_folder: null
    max_nbytes: null
    mmap_mode: r
  sweeper:
    _target_: hydra_plugins.minklocpp_study.resumable_optuna.ResumableOptunaSweeper
    sampler:
      _target_: optuna.samplers.TPESampler
      _partial_: true
      seed: 42
      n_startup_trials: 4
    direction: maximize
    storage: sqlite:///${mkdir:${paths.log_dir}/optuna}/loss_weights.db
    study_name: minklocpp_loss_weights
    n_trials: 12
    n_jobs: 2
    max_failure_rate: 0.0
    search_space: null
    custom_search_space: minklocpp.tasks.search.loss_weights
    params:
      loss.alpha: interval(0.0, 1.0)
    heartbeat_interval_s: 30
    stale_after_s: 300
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
        class: logging.FileHandler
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
  output_subdir: .hydra
  overrides:
    hydra:
    - hydra.sweeper.n_jobs=2
    - hydra/launcher=parallel_cpu
    - hydra.sweep.dir=logs/train/multiruns/optuna
    task:
    - loss.alpha=0.30969054943153185
    - loss.beta=0.38915045161047296
    - hparams_search=loss_weights
    - threads=1
    - paths.data_dir=/work/main/data
  job:
    name: train
    chdir: false
    override_dirname: hparams_search=loss_weights,loss.alpha=0.30969054943153185,loss.beta=0.38915045161047296,paths.data_dir=/work/main/data,threads=1
    id: train_7
    num: 7
    config_name: train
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
    cwd: /work/exp
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/exp/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/exp/logs/train/multiruns/optuna/7
    choices:
      debug: null
      hparams_search: loss_weights
      experiment: null
      logger: tensorboard
      modality: multimodal
      preset: sweep
      callbacks: default
      trainer: default
      scheduler: multistep
      optimizer: adam
      loss: multi_head
      fusion: concat
      image_pooling: gem
      cloud_pooling: gem
      sparse_backend: torch
      cloud_block: eca
      cloud_backbone: minkloc
      model: minklocpp
      augment: authors
      data: synthetic_val3
      data/loader: default
      paths: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: resumable_optuna
      hydra/launcher: parallel_cpu
      hydra/output: default
  verbose: false
