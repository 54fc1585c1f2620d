# The MinkLoc3Dv2 recipe as published, as far as 2 CPU cores go (issue 26), planned before its runs: the v2 loss
# (truncated Smooth-AP, tau 0.01, the 4 closest positives per anchor) and backbone, fixed batches of 128 through
# the staged backward (module.batch_split_size=32), Adam at LR 1e-3 for every branch, 6 elements of one place per
# sampler group (data.loader.positives_per_place=6: 5.1 positives per element in its batch, 75 % of elements with
# more than the 4 the loss keeps; pairs give 1.9), unit descriptors (raw ones do not learn here:
# docs/minkloc3dv2.md); 1024 points and the authors' augmentations (preset=converged). The published batch is
# 2048 (Oxford's 21.7 k tuples give ~10 steps per epoch, for 400 epochs); 128 of the benchmark's 1014 tuples give
# ~10 steps per epoch too, so the v2 rows train 120 epochs with the LR x0.1 at 80 (1,200 steps; the paper's
# schedule drops at 250 of 400) rather than preset=converged's 60. MinkLoc3D and MinkLoc++ are the models on their
# own recipe: modality_converged's 3D and RGB + 3D runs (from:, seeds 1-5 as planned there; the comparisons pair
# the seeds both arms have, 1-3). Every row is labelled with its batch, positives, LR and normalisation.
# Measured before the plan (one thread, load 5 on the 2 cores from two training runs): one batch of 132 (groups
# of 6) 6.7-10.1 s, 61 ms per element against 36 ms for the batch-32 recipe of recipes_converged in the same
# process (1.7x: the staged backward's second forward); from recipes_converged's 20-21 min per 60 epochs that is
# ~33 s per epoch on an unloaded core, ~66 min per MinkLoc3Dv2 run and ~85 min per MinkLoc++ v2 run.
# A v2 seed whose best validation AR@1 of its last 20 % of epochs is > 1 point above the best before them has not
# reached its plateau; the table says so, and the verdict stays this plan's (a longer budget is a new plan).
#   python src/plan.py docs/results/recipes_v2_converged/plan.yaml [--jobs 2] [--commit] [--list]
table: recipes_v2_converged
dataset: synthetic
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: null
seeds: [1, 2, 3]
arms:
  - row: "MinkLoc3D (batch 16 growing to 256, pairs, LR 0.003, raw descriptors)"
    overrides: experiment=minkloc3d_gem preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: 3D}
    seeds: [1, 2, 3, 4, 5]
    done: [1, 2]
  - row: "MinkLoc++ (batch 16 growing to 160, pairs, LR 0.003 (image 0.001), raw descriptors)"
    overrides: experiment=minklocpp preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: RGB + 3D}
    seeds: [1, 2, 3, 4, 5]
    done: [1]
  - row: "MinkLoc3Dv2 (batch 128 in chunks of 32, 6 per place, LR 0.001, unit descriptors)"
    overrides: "experiment=minkloc3dv2 preset=converged_round2 trainer.max_epochs=120 'scheduler.milestones=[80]' data.loader.batch_size=128 module.batch_split_size=32 data.loader.positives_per_place=6 optimizer.lr=1e-3 model.normalize_descriptors=true +ablation.table=recipes_v2_converged"
    done: []
  - row: "MinkLoc++, v2 recipe (batch 128 in chunks of 32, 6 per place, LR 0.001, unit descriptors)"
    overrides: "experiment=minklocpp_v2 preset=converged_round2 trainer.max_epochs=120 'scheduler.milestones=[80]' data.loader.batch_size=128 module.batch_split_size=32 data.loader.positives_per_place=6 optimizer.lr=1e-3 module.lr_overrides.image=1e-3 model.normalize_descriptors=true +ablation.table=recipes_v2_converged"
    done: []
claims:
  - text: "MinkLoc3Dv2 on its published recipe (batch ≥ 128 through the staged backward, several positives per anchor, LR 1e-3) beats MinkLoc3D"
  - text: "MinkLoc++ on the published v2 recipe beats MinkLoc3Dv2 on it"
  - text: "MinkLoc++ on the published v2 recipe beats MinkLoc++"
