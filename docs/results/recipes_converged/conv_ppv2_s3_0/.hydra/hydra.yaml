hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: logs/train/multiruns/conv_ppv2_s3
    subdir: ${hydra.job.num}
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
    - hydra.sweep.dir=logs/train/multiruns/conv_ppv2_s3
    - hydra.mode=MULTIRUN
    task:
    - experiment=minklocpp_v2
    - trainer.max_epochs=60
    - scheduler.milestones=[40]
    - data.loader.batch_size=32
    - module.batch_split_size=null
    - model.normalize_descriptors=True
    - preset=converged
    - seed=3
    - +ablation.table=recipes_converged
    - threads=1
    - paths.data_dir=/work/main/data
  job:
    name: train
    chdir: false
    override_dirname: +ablation.table=recipes_converged,data.loader.batch_size=32,experiment=minklocpp_v2,model.normalize_descriptors=True,module.batch_split_size=null,paths.data_dir=/work/main/data,preset=converged,scheduler.milestones=[40],seed=3,threads=1,trainer.max_epochs=60
    id: '0'
    num: 0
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
    cwd: /work/exp5
    config_sources:
    - path: hydra.conf
      schema: pkg
      provider: hydra
    - path: /work/exp5/conf
      schema: file
      provider: main
    - path: ''
      schema: structured
      provider: schema
    output_dir: /work/exp5/logs/train/multiruns/conv_ppv2_s3/0
    choices:
      debug: null
      hparams_search: null
      experiment: minklocpp_v2
      logger: tensorboard
      modality: multimodal
      preset: converged
      callbacks: default
      trainer: default
      scheduler: multistep
      optimizer: adam
      loss: truncated_smoothap
      fusion: concat
      image_pooling: gem
      cloud_pooling: gem
      sparse_backend: torch
      cloud_block: eca
      cloud_backbone: minkloc3dv2
      model: minklocpp
      augment: authors
      data: synthetic
      data/loader: default
      paths: default
      hydra/env: default
      hydra/callbacks: null
      hydra/job_logging: default
      hydra/hydra_logging: default
      hydra/hydra_help: default
      hydra/help: default
      hydra/sweeper: basic
      hydra/launcher: basic
      hydra/output: default
  verbose: false
