# Oxford RobotCar as prepared by PointNetVLAD, with the MinkLoc++ images:
#   python src/prepare.py data=oxford data.root=/path/benchmark_datasets data.image_root=/path/images4lidar_small20
defaults:
  - loader: default
  - _self_

name: oxford
# the PointNetVLAD benchmark_datasets folder (holding oxford/<run>/...)
root: ???
# MinkLoc++ images <run>/<image_ts>.png (320x240) and lidar2image_ndx.pickle; null: LiDAR only
image_root: null
# Where prepare.py writes what it derives: the training / validation tuples, the test and validation
# evaluation sets, lidar2image_ndx.pickle when image_root has none, and minklocpp_prepared.json.
# The source folders (root, image_root, the authors' pickles and index) are only ever read: a file
# here that prepare did not write is never overwritten. The manifest records the source files by
# their path relative to root with size and hash, so a copied or moved dataset is still prepared.
prepared_dir: ${paths.data_dir}/prepared/${.name}

benchmark:
  _target_: minklocpp.data.benchmark.PNVBenchmark
  root: ${..root}
  image_root: ${..image_root}
  prepared_dir: ${..prepared_dir}
  # null: <image_root>/lidar2image_ndx.pickle if it exists (used as it is), else built in prepared_dir
  index_path: null
  location: oxford
  # PointNetVLAD baseline: train on all runs but the last, evaluate on these 23
  train_runs: null
  drop_last_train_run: true
  eval_runs: [5, 6, 7, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 22, 24, 31, 32, 33, 38, 39, 43, 44]
  # the four +-150 m test boxes of PointNetVLAD
  test_regions:
    - [5735712.768124, 620084.402381, 150.0]
    - [5735611.299219, 620540.270327, 150.0]
    - [5735237.358209, 620543.094379, 150.0]
    - [5734749.303802, 619932.693364, 150.0]
  # validation squares carved out of the training area; null picks one automatically
  val_regions: null
  val_half_size: 150.0
  positive_radius: 10.0
  negative_radius: 50.0
  eval_radius: 25.0
  num_images: 20
  image_pattern: "{run}/{timestamp}.png"
