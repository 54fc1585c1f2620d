# The synthetic town as RobotCar Seasons (the paper's Tab. VII, issue 32): the standard town (same seed, streets,
# buildings and test squares) driven nine times: an overcast reference sampled densely (evaluation submaps every
# reference_spacing_m along the whole route, so a 5 m / 10 degree criterion measures descriptors, not sampling),
# then one traversal per condition of the paper's table: dawn, dusk, overcast, rain, snow, sun (day), night and
# night-rain. The night ones are the seasons variant's (headlight-lit near field, dark far field, sensor noise;
# night_rain adds the rain's LiDAR dropouts and spurious near returns); docs/data.md has their measurement.
# True poses (heading included) are written beside the locations for the criterion (write_poses).
# Generated only when asked; its own name and folder, never pooled with the standard town's runs:
#   python src/prepare.py data=synthetic_seasons
#   python src/eval.py ckpt_path=<run trained on data=synthetic> data=synthetic_seasons eval/protocol=conditions
defaults:
  - synthetic
  - _self_

name: synthetic_seasons
root: ${paths.data_dir}/synthetic_seasons
generator:
  conditions: [overcast, dawn, dusk, overcast, rain, snow, day, night_headlights, night_rain]
  reference_run: 0
  reference_spacing_m: 2.0
  write_poses: true
