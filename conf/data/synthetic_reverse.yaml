# Reverse revisits (issue 31): the standard town (same seed, streets, buildings and test squares) driven four
# times: its day and overcast traversals exactly as data=synthetic drives them (runs 0 and 1: the same plans and
# bytes), then a day and an overcast traversal the other way round the loop (reverse_runs: clockwise, in the lane
# on the other side of the street), so every place of the test squares is revisited at ~180 degrees. The standard
# town has none: its 808 (query, database run) evaluations differ by at most 49 degrees in heading. True poses are
# written for the split (write_poses). Generated only when asked; its own folder:
#   python src/prepare.py data=synthetic_reverse
#   python src/eval.py ckpt_path=<run trained on data=synthetic> data=synthetic_reverse \
#       eval/directions=split eval/directions/poses=generated
defaults:
  - synthetic
  - _self_

name: synthetic_reverse
root: ${paths.data_dir}/synthetic_reverse
generator:
  conditions: [day, overcast, day, overcast]
  reverse_runs: [2, 3]
  write_poses: true
