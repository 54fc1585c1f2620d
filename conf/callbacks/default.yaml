# Callbacks are a dict so that one can be switched off with callbacks.<name>=null
checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.output_dir}/checkpoints
  # selection on the validation set only (never on the test set)
  monitor: val/ar1
  mode: max
  save_top_k: 1
  save_last: false
  # "_" keeps the score apart from the metric name (val_ar1_11.29); without a monitor: epoch{epoch:03d}
  filename: "epoch{epoch:03d}-val_ar1_{val/ar1:.2f}"
  auto_insert_metric_name: false
# checkpoints/last.ckpt after every epoch, to resume from (ckpt_path=last)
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
  limit: 160
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: epoch
# active triplets per modality, train vs validation, and a verdict (diagnostics.json)
diagnostics:
  _target_: minklocpp.training.diagnostics.DominatingModalityDiagnostics
  output_dir: ${paths.output_dir}
  tolerance: 0.05
# learning curves: val AR@1 per head, batch size, LR, active triplets per epoch (history.json)
history:
  _target_: minklocpp.training.history.EpochHistory
  output_dir: ${paths.output_dir}
# what TensorBoard shows beyond scalars (minklocpp/training/views.py, docs/tensorboard.md): the run as a row of
# the HPARAMS tab, retrieval galleries (validation every N epochs, test), the test set's failure map and the
# embedding projector
views:
  _target_: minklocpp.training.views.TensorBoardViews
  _convert_: all
  # the config groups chosen, read from the run's own record of its composition
  choices_file: ${paths.output_dir}/.hydra/hydra.yaml
  choices: [preset, experiment, data, modality, cloud_backbone, cloud_pooling, image_pooling, fusion,
            modality_dropout, loss]
  # the values compared (plain values; an image size [H, W] is shown as text)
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
  # validation gallery after every N-th epoch (0: never); queries per gallery (fixed by their identity)
  gallery_every_n_epochs: 5
  gallery_queries: 8
  test_gallery_queries: 8
  failure_map: true
  projector: true
  # a larger test set shows this many elements in the projector, chosen by identity
  projector_max_elements: 2000
  sprite_px: 32
