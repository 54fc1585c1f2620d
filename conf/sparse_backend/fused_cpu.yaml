# @package model.cloud.backbone.backend
# The torch backend's maps with fused gather-multiply-scatter kernels for float32 on CPU (AVX-512, one thread);
# compiled on first use (needs g++), everything else runs the torch backend's code
_target_: minklocpp.sparse.FusedCpuBackend
