# @package model.cloud.backbone.backend
# The default: the fastest backend that works here, at every thread count the run uses. The fused CPU kernels
# (fused_cpu) where they compile and pass a start-up self-check, else the pure-PyTorch torch backend; spconv is
# never chosen. A short measurement decides, cached per machine in ~/.cache/minklocpp/sparse_backend.json; the
# choice is logged and written to <run>/sparse_backend.json (minklocpp/sparse/auto_backend.py)
_target_: minklocpp.sparse.AutoBackend
# the measurements' cache: null (the default file) | "" (none: measure in every run) | a path
cache_file: null
