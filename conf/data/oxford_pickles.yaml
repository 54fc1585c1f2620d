# Oxford with the pickles the authors / PointNetVLAD publish, used as they are:
#   python src/train.py data=oxford_pickles data.root=/path/benchmark_datasets data.image_root=/path/images4lidar_small20
# The authors validate on test_queries_baseline.pickle (the test area) and select no checkpoint;
# here there is no validation retrieval set, so the last checkpoint is tested.
defaults:
  - loader: default
  - _self_

name: oxford
root: ???
image_root: null

benchmark:
  _target_: minklocpp.data.benchmark.ExistingPickles
  root: ${..root}
  image_root: ${..image_root}
  train_tuples: ${..root}/training_queries_baseline.pickle
  val_tuples: ${..root}/test_queries_baseline.pickle
  test_database: ${..root}/oxford_evaluation_database.pickle
  test_query: ${..root}/oxford_evaluation_query.pickle
  index_path: null
  image_pattern: "{run}/{timestamp}.png"
