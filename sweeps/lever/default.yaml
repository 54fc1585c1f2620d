# @package _global_
# The learning study's reference: the CPU default as landed before the study (preset=cpu, 20 image candidates).
lever:
  name: default
  changes: nothing
data:
  loader:
    train_image_window_s: null
