# NetVLAD with context gating
defaults:
  - netvlad
  - _self_
gating: true
