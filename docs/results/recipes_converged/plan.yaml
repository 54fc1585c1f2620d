# The recipe table at 60 epochs (preset=converged): the plan the verdicts of docs/results/claims.md are computed
# over. Written after the runs (issue 26); the commands of docs/results/README.md named seeds 1-3 of every model
# before they ran, and no seed was added. Not the published MinkLoc3Dv2 recipe (batches of 32, LR 3e-3).
table: recipes_converged
dataset: synthetic
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: 60
seeds: [1, 2, 3]
arms:
  - {row: MinkLoc3D, overrides: experiment=minkloc3d_gem preset=converged_round2 +ablation.table=recipes_converged, done: [1, 2, 3]}
  - {row: MinkLoc3Dv2, overrides: "experiment=minkloc3dv2 preset=converged_round2 trainer.max_epochs=60 'scheduler.milestones=[40]' data.loader.batch_size=32 module.batch_split_size=null model.normalize_descriptors=true +ablation.table=recipes_converged", done: [1, 2, 3]}
  - {row: MinkLoc++, overrides: experiment=minklocpp preset=converged_round2 +ablation.table=recipes_converged, done: [1, 2, 3]}
  - {row: "MinkLoc++, v2 recipe", overrides: "experiment=minklocpp_v2 preset=converged_round2 trainer.max_epochs=60 'scheduler.milestones=[40]' data.loader.batch_size=32 module.batch_split_size=null model.normalize_descriptors=true +ablation.table=recipes_converged", done: [1, 2, 3]}
claims:
  - text: MinkLoc3Dv2 beats MinkLoc3D
  - text: MinkLoc++, v2 recipe beats MinkLoc3Dv2
  - text: MinkLoc++, v2 recipe beats MinkLoc++
