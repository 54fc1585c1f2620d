# Paper Tab. IV at the converged budget (issue 26), planned before its runs: RGB, 3D and RGB + 3D, seeds 1-5
# each, preset=converged_round2 (60 epochs, LR x0.1 at epoch 40, the authors' augmentations, 1024 points). Every seed
# must meet the preset's plateau criterion (train longer where it does not, by the rule below; epochs: null lets
# the budget differ per run). The verdicts stay "pending" until every arm has every seed. src/plan.py trains the runs not done
# yet (seed-major), archives each the moment it finishes and adds its seed to the arm's done list:
#   python src/plan.py docs/results/modality_converged/plan.yaml [--jobs 2] [--commit] [--list]
# The 3D and RGB + 3D models of recipes_converged/ (seeds 1-3, df9c900) used these overrides; they are not
# counted here: this table's runs are trained with the code of the session that runs them.
# Train longer (fixed 2026-12-20, after the first four runs of modality_converged and before any other run of
# these plans; the same rule for every arm and seed): a seed whose validation AR@1 gained more than 1 point over
# the last 20 % of its epochs is continued from its last checkpoint by 12 epochs at a time (LR x0.1 stays), until
# it meets the criterion or has trained 120 epochs (minklocpp.reporting.plans.Plateau; src/plan.py does it).
table: modality_converged
dataset: synthetic
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: null
plateau: {points: 1.0, step: 12, max_epochs: 120}
seeds: [1, 2, 3, 4, 5]
arms:
  - row: RGB
    overrides: experiment=minklocrgb_gem preset=converged_round2 +ablation.table=modality_converged
    done: [1, 2, 3]
  - row: 3D
    overrides: experiment=minkloc3d_gem preset=converged_round2 +ablation.table=modality_converged
    done: [1, 2]
  - row: RGB + 3D
    overrides: experiment=minklocpp preset=converged_round2 +ablation.table=modality_converged
    done: [1]
claims:
  - text: RGB + 3D beats 3D only
  - text: RGB + 3D beats RGB only
  - text: 3D only beats RGB only
  - text: the learned image descriptor beats the best training-free one (hog)
  - text: the learned cloud descriptor beats the best training-free one (bev_grid)
  - text: the learned fused descriptor beats the best training-free one (fused)
