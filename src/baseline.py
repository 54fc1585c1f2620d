"""Score a training-free baseline (Scan Context, a BEV grid, a tiny image, HOG, their fusion) with the
PointNetVLAD protocol, its parameters tuned on the validation set.

    python src/baseline.py baseline=scan_context
    python src/baseline.py -m baseline=scan_context,bev_grid,tiny_image,hog,fused
"""

import hydra
from omegaconf import DictConfig

import minklocpp.resolvers  # noqa: F401  (config resolvers)
from minklocpp.tasks.baseline import run_baseline
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="baseline")
@clear_errors
def main(cfg: DictConfig) -> None:
    run_baseline(cfg)


if __name__ == "__main__":
    main()
