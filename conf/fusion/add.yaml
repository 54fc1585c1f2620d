# @package model.fusion
# cloud + image (needs equal sizes)
_target_: minklocpp.models.fusion.AddFusion
cloud_dim: ${model.cloud_dim}
image_dim: ${model.image_dim}
head: null
