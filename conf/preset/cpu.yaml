# @package _global_
# The embedded default: MinkLoc++ on the synthetic benchmark, sized for 2 CPU cores (<= 10 minutes
# for `python src/train.py` including data generation, training and testing).
# What differs from the paper's settings, and why (paper scale: preset=paper or experiment=minklocpp_paper):
#  - 1024 of the 4096 points per submap, voxel 0.02 (the sparser cloud keeps neighbourhoods occupied);
#  - images resized to 48x64 (the benchmark stores 96x128);
#  - the image branch starts from random weights (no ImageNet weights can be downloaded here), so it
#    gets the same learning rate as the rest (1e-3) instead of the fine-tuning rate 1e-4;
#  - 12 epochs, LR x0.1 at epoch 9; batches start at 16 elements (8 pairs) instead of 8.
trainer:
  max_epochs: 12
scheduler:
  milestones: [9]
module:
  lr_overrides:
    image: 1.0e-3
data:
  loader:
    max_points: 1024
    quantization_step: 0.02
    batch_size: 16
    val_batch_size: 64
    eval_batch_size: 32
    train_image_transform:
      size: [48, 64]
