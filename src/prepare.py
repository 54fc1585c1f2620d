"""Prepare a dataset: tuples, evaluation sets, lidar->image index (and the synthetic benchmark).

python src/prepare.py data=synthetic
python src/prepare.py data=oxford data.root=/path/benchmark_datasets data.image_root=/path/images4lidar_small20
python src/prepare.py data=kitti data.root=/path/kitti_odometry
"""

import hydra
from omegaconf import DictConfig

from minklocpp.tasks.prepare import prepare
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="prepare")
@clear_errors
def main(cfg: DictConfig) -> None:
    prepare(cfg)


if __name__ == "__main__":
    main()
