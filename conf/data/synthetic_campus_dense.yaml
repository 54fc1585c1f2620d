# The campus town (data=synthetic_campus) scanned by the dense LiDAR (conf/data/synthetic_lidar/dense.yaml: 192 beams
# per side, a scan line every 0.1 m, the box's losses refilled from the submap's own returns); same town, seed,
# traversals, cameras, test squares and layout, its own folder. Opt-in, generated only when asked:
#   python src/prepare.py data=synthetic_campus_dense
#   python src/eval.py ckpt_path=<run> data=synthetic_campus_dense
defaults:
  - synthetic_campus
  - synthetic_lidar@generator: dense
  - _self_

name: synthetic_campus_dense
root: ${paths.data_dir}/synthetic_campus_dense
