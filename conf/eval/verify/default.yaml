# Geometric verification of the top-k (docs/verification.md): each candidate registered onto the query (coarse BEV
# yaw search, small_gicp GICP), re-ranked, and the query's metric pose; results.json gets the key `verify`.
#   python src/eval.py ckpt_path=<run> eval/verify=default
#   python src/eval.py ckpt_path=<run> data=oxford_pickles data.root=... eval/verify=default eval/verify/metric=nominal
defaults:
  # each submap's pose and way back to metres: generated (the synthetic town's, written on first use) |
  # files (pointcloud_metric_20m.csv beside each run) | prepared (those data=custom / data=kitti write in
  # data.prepared_dir) | nominal (no metric frame: a stated scale)
  - metric: generated
  - _self_

_target_: minklocpp.evaluation.verification.VerificationProtocol
ks: [1, 5, 25]
# re-ranking score: confidence - distance_weight * (d / d_1 - 1); a candidate farther than max_distance_ratio * d_1
# in descriptor space gives no pose (look-alike streets far away fit as well as the right one)
distance_weight: 1.0
max_distance_ratio: 1.3
success_m: 2.0
success_deg: 5.0
# evenly spaced (query, database run) pairs verified (null: all; each costs up to max(ks) registrations)
max_pairs: 300
# descriptors verified (null: every one the model gives)
heads: null
# with eval.loop_closure.enabled=true: the earlier frames verified per query (results.json: loop_closure ... verified)
loop_closure_k: 5
verifier:
  _target_: minklocpp.verification.Verifier
  coarse:
    _target_: minklocpp.verification.BevYawSearch
    cell_m: 1.0
    size: 128
    yaw_steps: 36
    max_range_m: 40.0
    hypotheses: 2
    coarse_points: 1000
  fine:
    _target_: minklocpp.verification.SmallGicp
    registration_type: GICP
    # the target (each database submap, prepared once) and the points the fitness counts
    downsampling_m: 0.25
    inlier_m: 0.5
    num_threads: 1
    # wide from the coarse guess, a 2-iteration probe that ends pairs with < 60 % of the query within 1 m, tight;
    # each on the query at source_downsampling_m (null: downsampling_m); docs/verification.md: the measurement
    stages:
      - {_target_: minklocpp.verification.GicpStage, correspondence_m: 3.0, source_downsampling_m: 0.5,
         max_iterations: 8, rotation_epsilon_deg: 0.1, translation_epsilon_m: 1.0e-3, min_inlier_share: 0.5}
      - {_target_: minklocpp.verification.GicpStage, correspondence_m: 1.0, source_downsampling_m: 0.5,
         max_iterations: 2, rotation_epsilon_deg: 0.1, translation_epsilon_m: 1.0e-3, min_inlier_share: 0.6}
      - {_target_: minklocpp.verification.GicpStage, correspondence_m: 1.0, source_downsampling_m: null,
         max_iterations: 15, rotation_epsilon_deg: 0.01, translation_epsilon_m: 1.0e-4}
  min_points: 50
  min_inlier_ratio: 0.6
  max_rmse_m: 0.35
  max_correction_m: 4.0
  max_correction_deg: 12.0
  max_rival: 0.95
