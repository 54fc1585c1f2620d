# @package _global_
# Image window, alpha = beta = 1/3, and learning rate 3e-3 for the cloud branch and the fusion (the image
# branch keeps 1e-3: at 3e-3 it learned less, see lr_3e-3).
defaults:
  - default
  - _self_
lever:
  name: window_thirds_cloud_lr
  changes: data.loader.train_image_window_s=0.65 loss.alpha=0.333 loss.beta=0.333 optimizer.lr=3e-3
data:
  loader:
    train_image_window_s: 0.65
loss:
  alpha: 0.333
  beta: 0.333
optimizer:
  lr: 3.0e-3
module:
  lr_overrides:
    image: 1.0e-3
