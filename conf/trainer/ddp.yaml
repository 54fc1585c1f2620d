# Data-parallel training: gloo on CPU, NCCL on GPU. trainer.devices=N processes (or GPUs) per node,
# trainer.num_nodes=M nodes. Each rank trains on its own batches of positive pairs.
defaults:
  - default
  - _self_
strategy: ddp
devices: 2
num_nodes: 1
sync_batchnorm: false
