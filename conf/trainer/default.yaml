_target_: lightning.Trainer
default_root_dir: ${paths.output_dir}
accelerator: auto
devices: 1
max_epochs: 60
precision: 32-true
# the training loader is rebuilt each epoch: batches of pairs are regenerated at the current batch size
reload_dataloaders_every_n_epochs: 1
# the pair sampler shards batches across ranks itself
use_distributed_sampler: false
num_sanity_val_steps: 0
check_val_every_n_epoch: 1
log_every_n_steps: 10
deterministic: false
enable_progress_bar: true
enable_model_summary: true
