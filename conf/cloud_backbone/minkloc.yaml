# @package model.cloud.backbone
# MinkLoc++'s (and MinkLoc3D's) sparse FPN: conv0 k5, three stride-2 stages of planes 32-64-64 with
# one residual block each, one top-down step (the pooled map is at stride 4); out = model.cloud_dim
_target_: minklocpp.models.cloud.MinkFPN
in_channels: 1
out_channels: ${model.cloud_dim}
planes: [32, 64, 64]
layers: [1, 1, 1]
num_top_down: 1
conv0_kernel_size: 5
# block: group cloud_block (eca | basic); backend: group sparse_backend (auto | torch | fused_cpu | spconv)
