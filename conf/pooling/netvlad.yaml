# NetVLAD (PointNetVLAD's NetVLADLoupe, 64 clusters); sizes follow the branch's feature_size
_target_: minklocpp.models.pooling.NetVLAD
feature_size: ${..feature_size}
output_dim: ${..feature_size}
cluster_size: 64
gating: false
# false reproduces the authors' zero padding of sparse samples inside the soft assignment
mask_padding: false
