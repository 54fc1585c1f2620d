"""Evaluate a checkpoint with the PointNetVLAD protocol (AR@1, AR@1%, Recall@N per descriptor).

python src/eval.py ckpt_path=logs/train/runs/<run>/checkpoints/last.ckpt
python src/eval.py ckpt_path=<run dir> data=kitti data.root=/path/kitti_odometry
"""

import hydra
from omegaconf import DictConfig

import minklocpp.resolvers  # noqa: F401  (config resolvers)
from minklocpp.tasks.evaluate import evaluate
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="eval")
@clear_errors
def main(cfg: DictConfig) -> None:
    evaluate(cfg)


if __name__ == "__main__":
    main()
