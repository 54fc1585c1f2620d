# @package model
# MinkLoc++v2's remedy for a dominating modality (CSIRO's M3GA-Wild recipe): in training, each sample loses
# one modality (cloud or image, uniformly) from the fused descriptor with probability `rate`
modality_dropout:
  _target_: minklocpp.models.modality_dropout.ModalityDropout
  rate: 0.667
  modalities: [cloud, image]
