# @package model
# drop only the cloud descriptor from the fused one, with probability `rate` per training sample
modality_dropout:
  _target_: minklocpp.models.modality_dropout.ModalityDropout
  rate: 0.667
  modalities: [cloud]
