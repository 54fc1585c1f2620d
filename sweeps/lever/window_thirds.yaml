# @package _global_
# The two levers that helped, together: image window +-0.65 s and alpha = beta = 1/3.
defaults:
  - default
  - _self_
lever:
  name: window_thirds
  changes: data.loader.train_image_window_s=0.65 loss.alpha=0.333 loss.beta=0.333
data:
  loader:
    train_image_window_s: 0.65
loss:
  alpha: 0.333
  beta: 0.333
