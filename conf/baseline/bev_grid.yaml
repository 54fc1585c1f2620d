# A bird's-eye-view grid: log point count and max height per cell, L2
name: bev_grid
# the parameters below are the best of the grid on the synthetic validation set (tune=false uses them)
descriptor:
  _target_: minklocpp.baselines.BEVGrid
  cells: 24
  height_weight: 0.0
grid:
  cells: [8, 12, 16, 24, 32]
  height_weight: [0.0, 0.5, 1.0, 2.0]
