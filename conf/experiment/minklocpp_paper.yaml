# @package _global_
# Paper-scale MinkLoc++ (3D + RGB): 4096 points, 320x240 images (the synthetic benchmark is
# regenerated at that size), 60 epochs with the LR x0.1 at epoch 40, batch 8 -> 160.
# Meant for a GPU: python src/train.py experiment=minklocpp_paper trainer=gpu
trainer:
  max_epochs: 60
scheduler:
  milestones: [40]
data:
  loader:
    max_points: null
    val_batch_size: 160
    eval_batch_size: 64
    num_workers: 8
  # the synthetic benchmark at the paper's image size, in its own folder
  root: ${paths.data_dir}/synthetic_paper
  generator:
    camera:
      image_size: [240, 320]
