"""Train MinkLoc++ and test the validation-selected checkpoint.

python src/train.py                                  # the embedded default (synthetic benchmark, CPU)
python src/train.py fusion=concat loss.alpha=0.5     # any config group / value
python src/train.py preset=paper trainer=gpu         # paper-scale settings (GPU)
python src/train.py ckpt_path=last                   # resume the newest interrupted run
python src/train.py --explain loss.alpha preset=sweep_round2  # where a value comes from (src/explain.py), no run
"""

import sys

import hydra
from omegaconf import DictConfig

import minklocpp.resolvers  # noqa: F401  (config resolvers)
from minklocpp.tasks import explain
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
@clear_errors
def main(cfg: DictConfig) -> float | None:
    from minklocpp.tasks.train import train  # here: `--explain` needs none of the training stack

    return train(cfg)


if __name__ == "__main__":
    if "--explain" in sys.argv[1:]:
        sys.exit(explain.main([a for a in sys.argv[1:] if a != "--explain"], "train", "train.py --explain"))
    main()
