# Max pooling (MAC)
_target_: minklocpp.models.pooling.MAC
