# The business town (data=synthetic_business) scanned by the dense LiDAR (conf/data/synthetic_lidar/dense.yaml: 192 beams
# per side, a scan line every 0.1 m, the box's losses refilled from the submap's own returns); same town, seed,
# traversals, cameras, test squares and layout, its own folder. Opt-in, generated only when asked:
#   python src/prepare.py data=synthetic_business_dense
#   python src/eval.py ckpt_path=<run> data=synthetic_business_dense
defaults:
  - synthetic_business
  - synthetic_lidar@generator: dense
  - _self_

name: synthetic_business_dense
root: ${paths.data_dir}/synthetic_business_dense
