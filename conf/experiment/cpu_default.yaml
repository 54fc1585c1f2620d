# @package _global_
# The embedded default: MinkLoc++ on the synthetic benchmark, sized for 2 CPU cores (<= 10 minutes
# for `python src/train.py` including data generation, training and testing).
# Paper-scale settings: experiment=minklocpp_paper.
trainer:
  max_epochs: 8
scheduler:
  milestones: [6]
data:
  loader:
    # 1024 of the 4096 stored points per submap
    max_points: 1024
    val_batch_size: 64
    eval_batch_size: 32
