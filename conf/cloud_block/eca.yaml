# @package model.cloud.backbone.block
# Residual block with ECA channel attention after the second BN (MinkLoc++)
_target_: minklocpp.models.cloud.ECABasicBlock
_partial_: true
