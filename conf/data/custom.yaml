# Your own data: scans, a pose file and optional images per run (README "Your own data"):
#   python src/validate.py data=custom data.root=/path/my_data
#   python src/prepare.py  data=custom data.root=/path/my_data [data/poses=tum] [data/split=traversal]
# <root>/<run>/scans/<stem>.{bin,pcd,ply,npy}, <root>/<run>/<pose file>, <root>/<run>/images/<stem>.png
# (<root> itself may be the one run). The sources are only read; everything derived goes to prepared_dir.
defaults:
  - loader: default
  - poses: csv
  # how a scan file's name gives its time: stem (a timestamp) | frame_index (the pose row)
  - scan_times: stem
  - submaps: single
  - split: time
  # data/images=frames adds camera frames; without it the dataset is LiDAR only (modality=cloud)
  - images: null
  - _self_

name: custom
root: ???
prepared_dir: ${paths.data_dir}/prepared/${.name}

benchmark:
  _target_: minklocpp.data.benchmark.CustomBenchmark
  root: ${..root}
  prepared_dir: ${..prepared_dir}
  scan_dir: scans
  scans:
    _target_: minklocpp.data.custom.readers.ScanReader
    suffixes: [.bin, .pcd, .ply, .npy]
    # .bin: raw little-endian values, this many per point (KITTI: float32 x, y, z, reflectance)
    bin_columns: 4
    bin_dtype: float32
  # 4x4 scan frame -> pose frame (row-major nested list); null: identity
  sensor_to_pose: null
  # a scan between two poses further apart than this (s) has no pose
  max_pose_gap_s: 1.0
  pipeline:
    _target_: minklocpp.data.custom.submaps.CloudPipeline
    # points per stored submap; null: all that remain (then set data.loader.num_points=null)
    num_points: ${data.loader.num_points}
    min_range: 2.0
    max_range: 50.0
    z_min: null
    z_max: null
    # off for sensors that see no ground (indoor, handheld, aerial)
    ground_removal: true
    ground_height: 0.25
    # voxel-grid average in metres before the fixed-count downsampling; null: none
    voxel_m: null
    # null: PointNetVLAD normalisation (centroid, mean radius 0.5); metres: sensor-centred, divided by
    # scale_m, so data.loader.quantization_step is quantization_step * scale_m metres for every submap
    scale_m: null
    mean_radius: 0.5
    negate: true
  # run names; null: all. train_runs: [] makes an evaluation-only dataset
  runs: null
  train_runs: null
  eval_runs: null
  # squares [northing, easting, half_size] in metres; null: one chosen from the data; []: none
  test_regions: null
  test_half_size: 100.0
  val_regions: null
  val_half_size: 50.0
  positive_radius: 10.0
  negative_radius: 50.0
  eval_radius: 25.0
  seed: 0
