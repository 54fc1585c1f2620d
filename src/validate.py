"""Scan a dataset and report every problem; exit status 1 if any error was found.

python src/validate.py data=oxford data.root=/path/benchmark_datasets data.image_root=/path/images
"""

import sys

import hydra
from omegaconf import DictConfig

from minklocpp.tasks.validate import validate
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="prepare")
@clear_errors
def main(cfg: DictConfig) -> None:
    status = validate(cfg)
    if status:
        sys.exit(status)


if __name__ == "__main__":
    main()
