# Jobs of a multirun in parallel on this machine (joblib/loky processes). Give each job its share
# of the cores: e.g. 2 jobs on 2 cores with threads=1:
#   python src/train.py -m --config-dir sweeps +sweep=pooling hydra/launcher=parallel_cpu threads=1
defaults:
  - joblib
n_jobs: 2
