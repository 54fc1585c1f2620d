# Evaluation of a checkpoint: python src/eval.py ckpt_path=<checkpoint file | run dir | last>
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - loss: multi_head
  - modality: multimodal
  - trainer: default
  - logger: tensorboard
  - debug: null

task_name: eval
seed: 42
threads: null
ckpt_path: ???
# which evaluation set of the dataset: test | val
eval_set: test

data:
  loader:
    test_set: ${eval_set}

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
