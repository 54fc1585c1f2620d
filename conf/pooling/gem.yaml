# Generalised mean pooling, one trainable exponent initialised to 3
_target_: minklocpp.models.pooling.GeM
p: 3.0
eps: 1.0e-6
trainable: true
