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
