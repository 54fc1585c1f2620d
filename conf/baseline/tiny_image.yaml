# Tiny image (Torralba et al. 2008): grey thumbnail, zero mean, unit norm, L2
name: tiny_image
descriptor:
  _target_: minklocpp.baselines.TinyImage
  height: 16
  width: 16
grid:
  height: [6, 12, 16, 24, 32]
  width: [8, 16, 32]
