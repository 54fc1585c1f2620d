# The best cloud and the best image baseline fused by a weighted sum of their median-normalised
# distances; the two parts start from their own tuned parameters (set here), the weight is tuned.
name: fused
descriptor:
  _target_: minklocpp.baselines.DistanceFusion
  cloud:
    _target_: minklocpp.baselines.BEVGrid
    cells: 24
    height_weight: 0.0
  image:
    _target_: minklocpp.baselines.HOG
    height: 48
    width: 64
    cell: 4
    bins: 9
  image_weight: 0.8  # the best of the grid on the synthetic validation set
grid:
  image_weight: [0.0, 0.2, 0.35, 0.5, 0.65, 0.8, 1.0]
