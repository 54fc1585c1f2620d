# An unseen town for the refined protocol (issue 31; PointNetVLAD's residential area): small detached houses of
# one or two floors behind front gardens, narrow gaps filled with hedges and fences, trees along most kerbs and
# between the houses, cars parked on most streets. The standard town's sensors, conditions and data layout; its own
# streets (a 1.35 km staircase loop of 70-85 m blocks), test squares (52 % of the route) and folder:
#   python src/prepare.py data=synthetic_residential
#   python src/eval.py ckpt_path=<run trained on data=synthetic> data=synthetic_residential
defaults:
  - synthetic
  - _self_

name: synthetic_residential
root: ${paths.data_dir}/synthetic_residential
generator:
  seed: 2016
  town:
    origin_northing: 5733300.0
    origin_easting: 617600.0
    block_widths_m: [80.0, 75.0, 85.0, 70.0, 80.0]
    block_heights_m: [75.0, 85.0, 70.0, 80.0]
    route_map: ["##...", "####.", ".####", "...##"]
    building_width_m: [7.0, 12.0]
    building_depth_m: [8.0, 12.0]
    floors: [1, 2]
    floor_height_m: [2.7, 3.1]
    setback_m: [3.0, 7.0]
    flush_prob: 0.05
    gap_prob: 0.8
    gap_m: [2.5, 7.0]
    gap_fill_prob: 0.8
    # wall, fence, hedge
    gap_fill_weights: [0.1, 0.35, 0.55]
    gap_tree_prob: 0.8
    tower_prob: 0.0
    shop_prob: 0.02
    tree_side_prob: 0.85
    tree_spacing_m: [6.0, 12.0]
    sign_side_prob: 0.3
    parking_side_prob: 0.8
  test_regions:
    - [5733406.0, 617680.0, 80.0]
    - [5733351.0, 617990.0, 80.0]
    - [5733582.0, 617755.0, 80.0]
  val_regions:
    - [5733333.0, 617840.0, 45.0]
