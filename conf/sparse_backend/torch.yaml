# @package model.cloud.backbone.backend
# Pure-PyTorch sparse convolution (exact; CPU and CUDA; nothing to compile)
_target_: minklocpp.sparse.TorchBackend
