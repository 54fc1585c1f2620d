# @package model.cloud.backbone
# MinkLoc3Dv2's wider FPN (models/minkloc3dv2.txt of jac99/MinkLoc3Dv2): conv0 k5, four stride-2
# stages of planes 64-128-64-32 with one ECA block each, two top-down steps (the pooled map is again
# at stride 4, lateral from the 128-plane stage); out = model.cloud_dim (256 in MinkLoc3Dv2, GeM)
_target_: minklocpp.models.cloud.MinkFPN
in_channels: 1
out_channels: ${model.cloud_dim}
planes: [64, 128, 64, 32]
layers: [1, 1, 1, 1]
num_top_down: 2
conv0_kernel_size: 5
# block: group cloud_block (eca | basic); backend: group sparse_backend (auto | torch | fused_cpu | spconv)
