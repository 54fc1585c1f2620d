# An unseen town for the refined protocol (issue 31; PointNetVLAD's university sector): a campus of large
# free-standing buildings set back behind open lawns, wide gaps between them, few walls, trees in the open space and along the roads
# (without them a stretch of open lawn leaves a submap nothing but ground).
# The standard town's sensors, conditions and data layout; its own streets (a 1.5 km loop of 140-170 m blocks),
# test squares (42 % of the route) and folder. Generated only when asked (docs/generalisation.md):
#   python src/prepare.py data=synthetic_campus
#   python src/eval.py ckpt_path=<run trained on data=synthetic> data=synthetic_campus
defaults:
  - synthetic
  - _self_

name: synthetic_campus
root: ${paths.data_dir}/synthetic_campus
generator:
  seed: 2015
  town:
    origin_northing: 5736200.0
    origin_easting: 621400.0
    block_widths_m: [150.0, 170.0, 140.0]
    block_heights_m: [140.0, 160.0]
    route_map: ["###", "##."]
    building_width_m: [24.0, 55.0]
    building_depth_m: [18.0, 35.0]
    floors: [2, 5]
    setback_m: [4.0, 12.0]
    flush_prob: 0.0
    gap_prob: 0.6
    gap_m: [10.0, 30.0]
    gap_fill_prob: 0.15
    gap_tree_prob: 0.8
    tower_prob: 0.05
    shop_prob: 0.05
    tree_side_prob: 0.9
    tree_spacing_m: [10.0, 18.0]
    parking_side_prob: 0.3
  test_regions:
    - [5736200.0, 621425.0, 80.0]
    - [5736340.0, 621792.0, 80.0]
    - [5736500.0, 621582.0, 80.0]
  val_regions:
    - [5736200.0, 621674.0, 45.0]
