# @package model.cloud.backbone.backend
# The torch backend's maps with fused gather-multiply-scatter kernels for float32 on CPU (AVX-512 or AVX2 + FMA,
# on torch's intra-op threads); compiled on first use (needs g++), everything else runs the torch backend's code
_target_: minklocpp.sparse.FusedCpuBackend
# the kernel variant: null (MINKLOCPP_FUSED_ISA if set, else the best this CPU has) | avx512 | avx2
isa: null
