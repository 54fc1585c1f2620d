# An unseen town for the refined protocol (issue 31; PointNetVLAD's business district): tall dense blocks of six to
# fourteen floors built flush to the pavement, with high towers behind, few gaps (walled), shop fronts, few trees.
# The standard town's sensors, conditions and data layout; its own streets (a 1.4 km loop of 90-110 m blocks),
# test squares (47 % of the route) and folder:
#   python src/prepare.py data=synthetic_business
#   python src/eval.py ckpt_path=<run trained on data=synthetic> data=synthetic_business
defaults:
  - synthetic
  - _self_

name: synthetic_business
root: ${paths.data_dir}/synthetic_business
generator:
  seed: 2017
  town:
    origin_northing: 5735600.0
    origin_easting: 617900.0
    block_widths_m: [100.0, 110.0, 95.0, 105.0]
    block_heights_m: [100.0, 90.0, 110.0]
    route_map: ["###.", "####", ".###"]
    building_width_m: [18.0, 40.0]
    building_depth_m: [15.0, 25.0]
    floors: [6, 14]
    floor_height_m: [3.4, 4.0]
    setback_m: [0.5, 2.0]
    flush_prob: 0.85
    gap_prob: 0.08
    gap_m: [3.0, 8.0]
    gap_fill_prob: 0.6
    # wall, fence, hedge
    gap_fill_weights: [0.8, 0.2, 0.0]
    gap_tree_prob: 0.2
    tower_prob: 0.5
    tower_floors: [4, 12]
    shop_prob: 0.7
    tree_side_prob: 0.15
    lamp_spacing_m: 25.0
    sign_side_prob: 0.8
    parking_side_prob: 0.4
  test_regions:
    - [5735600.0, 618066.0, 80.0]
    - [5735790.0, 618273.0, 80.0]
    - [5735900.0, 617912.0, 80.0]
  val_regions:
    - [5735600.0, 618298.0, 45.0]
