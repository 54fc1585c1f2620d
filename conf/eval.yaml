# Evaluation of a checkpoint: python src/eval.py ckpt_path=<checkpoint file | run dir | last>
# (a run dir or `last`: the checkpoint its training selected on validation). The model is fed as in
# training: its point count, voxel size and image size come from the checkpoint unless given here.
defaults:
  - _self_
  - paths: default
  - data: synthetic
  - modality: multimodal
  - trainer: default
  - logger: tensorboard
  - debug: null
  # per-condition localisation (the paper's Tab. VII): eval/protocol=conditions
  - eval/protocol: null
  # geometric verification and re-ranking of the top-k, a metric pose per query: eval/verify=default
  - eval/verify: null
  # same-direction and reverse revisits scored apart: eval/directions=split
  - eval/directions: null
  # the corruptions eval.corruptions may name
  - eval/available: default
  # the log file waits until the run directory is claimed (conf/hydra/job_logging/minklocpp.yaml)
  - override hydra/job_logging: minklocpp

task_name: eval
seed: 42
# torch intra-op threads: auto (the cores other processes leave free) | an int | null (torch's default)
threads: auto
ckpt_path: ???
# which evaluation set of the dataset: test | val
eval_set: test

data:
  loader:
    test_set: ${eval_set}

eval:
  # degraded queries against the clean database: names from `available` below, or [all]
  #   python src/eval.py ckpt_path=<run> eval.corruptions=[image_missing,point_dropout_50]
  corruptions: []
  # more evaluation sets of the dataset, each scored like eval_set, under "sets" in results.json; the
  # refined protocol: data=refined_pickles eval.sets=[oxford,business,residential,university]
  sets: []
  # revisit detection along each trajectory of eval_set (F1max, Recall@1), under "loop_closure":
  #   python src/eval.py ckpt_path=<run> data=kitti data.root=... eval.loop_closure.enabled=true
  #   python src/eval.py ckpt_path=<run> data=custom data.root=... eval_set=trajectory eval.loop_closure.enabled=true
  loop_closure:
    enabled: false
    # a top-1 within this many metres is a true loop; a query with an earlier frame this close is a revisit
    revisit_radius: 3.0
    # candidates are frames at least this many seconds older than the query
    exclusion_s: 30.0
    # null: every wrong top-1 is a false positive; a larger radius leaves the band between uncounted
    false_radius: null
    # each element's time: the dataset's element_times (KITTI: times.txt), else the file stem in microseconds
    times: ${oc.select:data.element_times,null}
  # the corruptions eval.corruptions may name: conf/eval/available/default.yaml (eval.available)

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  # Hydra's own files (.hydra/) are written by the task once its checks passed, and the log file only then
  # (hydra/job_logging: minklocpp): a refused launch leaves its directory as it was (minklocpp/tasks/launch.py)
  output_subdir: null
