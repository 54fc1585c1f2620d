# @package _global_
# The controlled dominating-modality experiment (sweeps/sweep/loss_weights_shortcut.yaml): the CPU
# default on the synthetic benchmark with the image shortcut on (data=synthetic_shortcut, its own folder), 10 epochs
# (LR x0.1 at epoch 8), about 10 minutes per run on one core. Two image settings differ from the
# standard benchmark, so that the image branch can find the shortcut within this budget:
#  - a training image is drawn among the 4 frames closest to the submap instead of 20: the synthetic
#    camera runs at 3 Hz, so 4 frames span ~1.3 s of driving, as the authors' 20 frames do on Oxford's
#    16 Hz camera (20 synthetic frames span ~6.7 s, ~50 m, and often show another street);
#  - no hue jitter (brightness, contrast and saturation jitter and random erasing stay): the murals'
#    place code is a colour code.
defaults:
  - cpu
  - override /augment: authors
  - override /data: synthetic_shortcut
  - _self_
trainer:
  max_epochs: 10
  enable_progress_bar: false
scheduler:
  milestones: [8]
data:
  loader:
    train_image_choices: 4
    train_image_transform:
      color_jitter: [0.2, 0.2, 0.2, 0.0]
