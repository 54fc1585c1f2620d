# Same-direction and reverse revisits scored apart (issue 31): a query evaluated against a database run is a reverse
# revisit when its heading differs from its nearest true neighbour's there by more than reverse_deg. R@1 (pooled)
# and AR@1 (mean over run pairs) per head and split; results.json gets the key `directions`.
#   python src/eval.py ckpt_path=<run> eval/directions=split                          # the standard town
#   python src/eval.py ckpt_path=<run> data=synthetic_reverse eval/directions=split eval/directions/poses=generated
defaults:
  # where the headings come from: trajectory (the heading of travel between a run's submaps) | generated (the
  # generator's true poses, written with write_poses: true)
  - poses: trajectory
  - _self_

_target_: minklocpp.evaluation.directions.DirectionSplit
reverse_deg: 90.0
