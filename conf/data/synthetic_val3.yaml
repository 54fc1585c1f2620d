# The synthetic benchmark with a validation set that can rank settings (the Optuna study's data,
# conf/hparams_search/): two more validation squares in the training area (half-size 60 m, where the
# route is densest and no test square is near), so the validation queries grow from 77 to about 2.4x
# that; the test set (squares, traversals, database) is the standard benchmark's, so its training-free
# baselines are the same numbers. The training area loses about 20 % of its submaps (1014 -> ~810
# training tuples). Its own name and folder: report.py never pools these runs with the standard ones.
defaults:
  - synthetic
  - _self_

name: synthetic_val3
root: ${paths.data_dir}/synthetic_val3
generator:
  val_regions:
    - [5734880.0, 619770.0, 75.0]
    - [5735066.0, 619867.0, 60.0]
    - [5735288.0, 620218.0, 60.0]
