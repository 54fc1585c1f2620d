"""Build a place index (faiss, exact by default) from a dataset with a trained model.

python src/index.py ckpt_path=logs/train/runs/<run>                 # the synthetic test database
python src/index.py ckpt_path=<run> index=hnsw out=logs/index/hnsw
"""

import hydra
from omegaconf import DictConfig

import minklocpp.resolvers  # noqa: F401  (config resolvers)
from minklocpp.tasks.build_index import build_index
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="index_build")
@clear_errors
def main(cfg: DictConfig) -> None:
    build_index(cfg)


if __name__ == "__main__":
    main()
