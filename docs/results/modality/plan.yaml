# Paper Tab. IV at 12 epochs: the plan the verdicts of docs/results/claims.md are computed over.
# Written after the runs (issue 26): these runs were not planned. claims_modality ran seeds 1-3 of every arm;
# seeds were then added to RGB (4, 5) and RGB + 3D (4-8) while "RGB + 3D beats RGB only" was not resolved, and
# 3D stayed at 3 seeds. The plan is therefore the first seeds every arm has, 1-3; the added seeds are
# exploratory: shown beside the verdicts, never in them (reporting/plans.py).
table: modality
dataset: synthetic
budget: 12 epochs (preset=cpu)
preset: cpu
epochs: 12
seeds: [1, 2, 3]
arms:
  - row: RGB
    overrides: +sweep=claims_modality experiment=minklocrgb_gem
    done: [1, 2, 3]
  - row: 3D
    overrides: +sweep=claims_modality experiment=minkloc3d_gem
    done: [1, 2, 3]
  - row: RGB + 3D
    overrides: +sweep=claims_modality experiment=minklocpp
    done: [1, 2, 3]
claims:
  - text: RGB + 3D beats 3D only
  - text: RGB + 3D beats RGB only
  - text: 3D only beats RGB only
  - text: the learned image descriptor beats the best training-free one (hog)
  - text: the learned cloud descriptor beats the best training-free one (bev_grid)
  - text: the learned fused descriptor beats the best training-free one (fused)
