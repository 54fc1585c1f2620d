# Export a trained network for deployment (cloud branch from raw points or voxels, image branch, fused model):
#   python src/export.py ckpt_path=<run dir | checkpoint | last> format=onnx|torchscript [out=<dir>]
# Writes <run>/export/<format>/{cloud,cloud_voxels,image,fused}.<onnx|pt> and manifest.json.
defaults:
  - _self_
  - paths: default
  # the log file waits until the run directory is claimed (conf/hydra/job_logging/minklocpp.yaml)
  - override hydra/job_logging: minklocpp

task_name: export
seed: 42
# torch intra-op threads: auto (the cores other processes leave free) | an int | null (torch's default)
threads: auto
ckpt_path: ???
# onnx (ONNX Runtime; safe to load) | torchscript (torch.jit; code: a trusted artefact only)
format: onnx
# null: <run>/export/<format>
out: null
# largest |exported - eager| accepted on the check clouds
tolerance: 1.0e-4

hydra:
  run:
    dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  # Hydra's own files (.hydra/) are written by the task once its checks passed, and the log file only then
  # (hydra/job_logging: minklocpp): a refused launch leaves its directory as it was (minklocpp/tasks/launch.py)
  output_subdir: null
