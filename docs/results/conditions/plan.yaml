# The paper's Tab. VII (RobotCar Seasons) on the synthetic town's seasons variant (issue 32), planned before any of
# its runs. The three learned rows are the converged modality table's models (docs/results/modality_converged/plan.yaml:
# RGB, 3D, RGB + 3D, seeds 1-5, preset=converged, trained on data=synthetic), trained once for both tables (`from:`):
# src/plan.py trains nothing here. Each of their runs, once archived there, is evaluated on data=synthetic_seasons
# with the conditions protocol (`evaluate.model` below) and archived into this folder (`evaluate.archive`).
# What `done` means here: src/plan.py records a seed in an arm's done list when the SOURCE table archives the
# training run (`from:`), so the done lists count TRAINED runs, not evaluated ones. The verdicts count EVALUATED
# runs (minklocpp.reporting.conditions.plan_state): a planned run is a conditions run archived in this folder, of
# data=synthetic_seasons, whose row is an arm, whose model's seed is one of the planned seeds and whose model came
# from the arm's source table (results.json conditions.model.table). A trained seed not yet evaluated keeps every
# claim "pending: k of 15 planned runs evaluated" (the claims table names it); any other conditions run is
# exploratory. The training-free baselines are descriptive rows, one deterministic run each (`evaluate.baselines`,
# their committed parameters: tune=false), in no claim. The claims are tested over the planned seeds only, seed by
# seed with the seeds x places rule of docs/statistics.md (paired per query for claims 1 and 3; claim 2 within
# the 3D row, rain against the other day conditions matched by place), Holm over the three (family "Tab. VII",
# minklocpp.reporting.claims.conditions_verdicts); verdicts stay "pending" until every arm has every seed evaluated.
table: conditions
dataset: synthetic_seasons
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: null
seeds: [1, 2, 3, 4, 5]
arms:
  - row: RGB
    overrides: experiment=minklocrgb_gem preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: RGB}
    done: [1, 2, 3]
  - row: 3D
    overrides: experiment=minkloc3d_gem preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: 3D}
    done: [1, 2]
  - row: RGB + 3D
    overrides: experiment=minklocpp preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: RGB + 3D}
    done: [1]
claims:
  - text: "in the day conditions but rain, RGB + 3D localises more queries than 3D only and than RGB only"
  - text: "rain lowers the 3D descriptor's localised share against the other day conditions"
  - text: "at night, 3D only and RGB + 3D localise more queries than RGB only"
# Not read by minklocpp.reporting.plans: how the runs of this table are made (<row> as src/plan.py names the
# training folders: rgb, 3d, rgb_3d; <seed> 1-5).
evaluate:
  data: python src/prepare.py data=synthetic_seasons
  model: python src/eval.py ckpt_path=logs/plans/modality_converged/<row>_s<seed> data=synthetic_seasons eval/protocol=conditions threads=1
  archive: python src/report.py <the eval run directory> --archive docs/results/conditions
  baselines: python src/baseline.py -m baseline=hog,tiny_image,bev_grid,scan_context,fused data=synthetic_seasons eval/protocol=conditions tune=false threads=1
  table: make tables
