# The MinkLoc3Dv2 recipe against MinkLoc++'s at 12 epochs: the plan the verdicts of docs/results/claims.md are
# computed over. Written after the runs (issue 26); claims_recipes and its halves named seeds 1-3 before they
# ran. MinkLoc3D and MinkLoc++ are the modality table's 3D and RGB + 3D models (MinkLoc++ seeds 4-8 exploratory).
# Not the published recipe: batches of 32 without the staged backward, LR 3e-3, unit descriptors.
table: recipes
dataset: synthetic
budget: 12 epochs (preset=cpu)
preset: cpu
epochs: 12
seeds: [1, 2, 3]
arms:
  - {row: MinkLoc3D, overrides: +sweep=claims_modality experiment=minkloc3d_gem, done: [1, 2, 3]}
  - {row: MinkLoc3D + the v2 backbone, overrides: +sweep=claims_modality experiment=minkloc3d_gem cloud_backbone=minkloc3dv2 ablation.table=recipes, done: [1, 2, 3], descriptive: true}
  - {row: MinkLoc3D + the v2 training, overrides: +sweep=claims_recipes experiment=minkloc3dv2 cloud_backbone=minkloc, done: [1, 2, 3], descriptive: true}
  - {row: MinkLoc3Dv2, overrides: +sweep=claims_recipes experiment=minkloc3dv2, done: [1, 2, 3]}
  - {row: MinkLoc++, overrides: +sweep=claims_modality experiment=minklocpp, done: [1, 2, 3]}
  - {row: "MinkLoc++, v2 recipe", overrides: +sweep=claims_recipes experiment=minklocpp_v2, done: [1, 2, 3]}
claims:
  - text: MinkLoc3Dv2 beats MinkLoc3D
  - text: MinkLoc++, v2 recipe beats MinkLoc3Dv2
  - text: MinkLoc++, v2 recipe beats MinkLoc++
