# Tiny image (Torralba et al. 2008): grey thumbnail, zero mean, unit norm, L2
name: tiny_image
# the parameters below are the best of the grid on the synthetic validation set (tune=false uses them)
descriptor:
  _target_: minklocpp.baselines.TinyImage
  height: 24
  width: 32
grid:
  height: [6, 12, 16, 24, 32]
  width: [8, 16, 32]
