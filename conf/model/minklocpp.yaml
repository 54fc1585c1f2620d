# MinkLoc++: MinkFPN+ECA cloud branch and ResNet18 image branch, late fusion.
# Descriptor sizes: k=128 per branch (256 fused); the single-modality configs use k=256.
_target_: minklocpp.models.minklocpp.MinkLocPP
cloud_dim: 128
image_dim: 128
# L2-normalise every branch's descriptor (MinkLoc3Dv2's normalize_embeddings; off in the authors' configs);
# model.cloud.normalize / model.image.normalize set one branch
normalize_descriptors: false
cloud:
  _target_: minklocpp.models.encoders.CloudEncoder
  feature_size: ${model.cloud_dim}
  normalize: false
  # backbone: group cloud_backbone (minkloc | minkloc3dv2)
  # pooling: group cloud_pooling
image:
  _target_: minklocpp.models.encoders.ImageEncoder
  feature_size: ${model.image_dim}
  # a local torchvision ResNet18 state dict (e.g. ImageNet weights); null: random init
  weights: null
  channels_last: true
  normalize: false
  # pooling: group image_pooling
# fusion: group fusion
