# A bird's-eye-view grid: log point count and max height per cell, L2
name: bev_grid
descriptor:
  _target_: minklocpp.baselines.BEVGrid
  cells: 16
  height_weight: 1.0
grid:
  cells: [8, 12, 16, 24, 32]
  height_weight: [0.0, 0.5, 1.0, 2.0]
