# @package _global_
# Paper scale (for GPUs): 4096 points at voxel 0.01, 320x240 images (the synthetic benchmark is
# regenerated at that size into its own folder), 60 epochs with the LR x0.1 at epoch 40, batches
# 8 -> x1.4 -> 160, image branch lr 1e-4 (fine-tuning ImageNet weights: model.image.weights=...).
trainer:
  max_epochs: 60
scheduler:
  milestones: [40]
data:
  loader:
    # the authors' 20 closest frames at Oxford's 16 Hz span +-0.6 s; the window keeps a lower-rate
    # camera (the synthetic 3 Hz one) to the same time span
    train_image_window_s: 0.65
    max_points: null
    quantization_step: 0.01
    batch_size: 8
    val_batch_size: 160
    eval_batch_size: 64
    num_workers: 8
  # synthetic benchmark only: its own folder, paper-size images
  root: ${paths.data_dir}/synthetic_paper
  generator:
    camera:
      image_size: [240, 320]
