"""Export a trained network (cloud branch with its kernel maps, image branch, fused model) for deployment.

python src/export.py ckpt_path=logs/train/runs/<run>                      # ONNX into <run>/export/onnx
python src/export.py ckpt_path=<run> format=torchscript                  # TorchScript (trusted artefact)
"""

import hydra
from omegaconf import DictConfig

import minklocpp.resolvers  # noqa: F401  (config resolvers)
from minklocpp.tasks.export import export
from minklocpp.tasks.errors import clear_errors


@hydra.main(version_base="1.3", config_path="../conf", config_name="export")
@clear_errors
def main(cfg: DictConfig) -> None:
    export(cfg)


if __name__ == "__main__":
    main()
