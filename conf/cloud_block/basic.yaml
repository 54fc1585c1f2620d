# @package model.cloud.backbone.block
# Plain residual block (MinkLoc3D, no attention)
_target_: minklocpp.models.cloud.BasicBlock
_partial_: true
