# L = (1 - alpha - beta) L_F + alpha L_PC + beta L_RGB; batch-hard triplet margin loss per head
_target_: minklocpp.losses.triplet.MultiHeadTripletLoss
# weight of the cloud-descriptor term (paper: 0.5)
alpha: 0.5
# weight of the image-descriptor term (paper: 0)
beta: 0.0
margin: 0.2
swap: true
