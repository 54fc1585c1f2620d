# Histograms of oriented gradients (Dalal & Triggs 2005) on the grey image, 2x2-cell blocks (L2-Hys), L2
name: hog
descriptor:
  _target_: minklocpp.baselines.HOG
  height: 48
  width: 64
  cell: 8
  bins: 9
grid:
  cell: [4, 8, 16]
  bins: [6, 9, 12]
