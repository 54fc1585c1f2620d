# @package _global_
# Training images only within +-0.65 s of the submap (the authors' 20 frames at Oxford's 16 Hz span +-0.6 s;
# at the synthetic 3 Hz camera: the 3-4 closest frames) instead of the 20 closest frames (+-3.3 s).
defaults:
  - default
  - _self_
lever:
  name: image_window
  changes: data.loader.train_image_window_s=0.65
data:
  loader:
    train_image_window_s: 0.65
