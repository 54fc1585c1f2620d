# Paper Tab. V at 12 epochs: the plan the verdicts of docs/results/claims.md are computed over.
# Written after the runs (issue 26). claims_pooling and claims_pooling_rgb named seeds 1-3 before they ran; the
# GeM rows are the modality table's 3D and RGB models, whose RGB seeds 4-5 were added for another claim. The
# plan is the first seeds every arm has, 1-3; RGB GeM seeds 4-5 are exploratory. The margin of the tie claim
# (the paper: GeM 86.8, MAC 86.9, NetVLAD 86.9, NetVLAD-CG 86.1) is stated here, after the runs.
table: pooling
dataset: synthetic
budget: 12 epochs (preset=cpu)
preset: cpu
epochs: 12
seeds: [1, 2, 3]
arms:
  - {row: 3D GeM, overrides: +sweep=claims_modality experiment=minkloc3d_gem, done: [1, 2, 3]}
  - {row: 3D MAC, overrides: +sweep=claims_pooling experiment=minkloc3d_mac, done: [1, 2, 3]}
  - {row: 3D SPoC, overrides: +sweep=claims_pooling experiment=minkloc3d_spoc, done: [1, 2, 3]}
  - {row: 3D NetVLAD, overrides: +sweep=claims_pooling experiment=minkloc3d_netvlad, done: [1, 2, 3]}
  - {row: 3D NetVLAD-CG, overrides: +sweep=claims_pooling experiment=minkloc3d_netvlad_cg, done: [1, 2, 3]}
  - {row: RGB GeM, overrides: +sweep=claims_modality experiment=minklocrgb_gem, done: [1, 2, 3]}
  - {row: RGB MAC, overrides: +sweep=claims_pooling_rgb experiment=minklocrgb_mac, done: [1, 2, 3]}
  - {row: RGB SPoC, overrides: +sweep=claims_pooling_rgb experiment=minklocrgb_spoc, done: [1, 2, 3]}
  - {row: RGB NetVLAD, overrides: +sweep=claims_pooling_rgb experiment=minklocrgb_netvlad, done: [1, 2, 3]}
  - {row: RGB NetVLAD-CG, overrides: +sweep=claims_pooling_rgb experiment=minklocrgb_netvlad_cg, done: [1, 2, 3]}
claims:
  - text: GeM is the best 3D pooling
  - text: GeM beats SPoC for RGB
  - text: "RGB poolings other than SPoC are alike: GeM within ±3 AR@1 of MAC, NetVLAD and NetVLAD-CG"
    margin: 3.0
