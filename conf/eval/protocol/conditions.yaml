# The paper's Tab. VII (RobotCar Seasons): every labelled traversal but the reference is one query split, named
# by its condition, localised against the reference traversal's database. A query is localised when the pose of
# its top-1 match lies within distance_m and angle_deg of its own; Recall@1 (top-1 within recall_radius_m) beside
# it, and the oracle (the database entry nearest in position). results.json gets the key `conditions`.
#   python src/eval.py ckpt_path=<run> data=synthetic_seasons eval/protocol=conditions
#   python src/baseline.py baseline=hog data=synthetic_seasons eval/protocol=conditions tune=false
# Real data (the authors' pickles): eval/protocol/labels=runs eval/protocol/poses=trajectory (docs/data.md).
defaults:
  # which run is which condition, and the database run: generated (the synthetic manifest) | runs (a mapping)
  - labels: generated
  # the poses of the criterion: generated (the generator's true poses) | trajectory (positions, heading of travel)
  - poses: generated
  - _self_

_target_: minklocpp.evaluation.conditions.ConditionsProtocol
distance_m: 5.0
angle_deg: 10.0
# Recall@1 beside the criterion: the top-1 within this radius of the query's recorded position (the usual rule)
recall_radius_m: 25.0
# conditions shown under "night" in the table; the others are day conditions
night: [night, night_headlights, night_rain]
# one place (the unit the paired statistics resample) per this many metres of the reference trajectory
place_m: 20.0
