# @package model.fusion
# [cloud, image] concatenation (MinkLoc++)
_target_: minklocpp.models.fusion.ConcatFusion
cloud_dim: ${model.cloud_dim}
image_dim: ${model.image_dim}
head: null
