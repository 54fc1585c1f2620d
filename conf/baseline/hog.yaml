# Histograms of oriented gradients (Dalal & Triggs 2005) on the grey image, 2x2-cell blocks (L2-Hys), L2
name: hog
# the parameters below are the best of the grid on the synthetic validation set (tune=false uses them)
descriptor:
  _target_: minklocpp.baselines.HOG
  height: 48
  width: 64
  cell: 4
  bins: 9
grid:
  cell: [4, 8, 16]
  bins: [6, 9, 12]
