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
# where tuples / evaluation pickles are written (the PointNetVLAD convention: inside root)
prepared_dir: ${.root}

benchmark:
  _target_: minklocpp.data.benchmark.PNVBenchmark
  root: ${..root}
  image_root: ${..image_root}
  prepared_dir: ${..prepared_dir}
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
