"""Train MinkLoc++ and test the validation-selected checkpoint.

    python src/train.py                                  # the embedded default (synthetic benchmark, CPU)
    python src/train.py fusion=concat loss.alpha=0.5     # any config group / value
    python src/train.py preset=paper trainer=gpu         # paper-scale settings (GPU)
    python src/train.py ckpt_path=last                   # resume the newest interrupted run
"""

import hydra
from omegaconf import DictConfig

import minklocpp.resolvers  # noqa: F401  (config resolvers)
from minklocpp.tasks.train import train
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
@clear_errors
def main(cfg: DictConfig) -> float | None:
    return train(cfg)


if __name__ == "__main__":
    main()
