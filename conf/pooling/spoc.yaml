# Average pooling (SPoC)
_target_: minklocpp.models.pooling.SPoC
