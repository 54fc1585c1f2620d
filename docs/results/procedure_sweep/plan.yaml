# The paper's procedure (Sec. III-B), step 2: tune the non-dominating modality's loss weight on validation
# (issue 26), planned before its runs. Step 1 (the diagnostic on loss_weights_converged's alpha = beta = 0 runs,
# seeds 1-5) names the dominating modality; the weight of the other one is tuned with the dominating one's at 0:
# alpha (the cloud term) when RGB dominates, beta (the image term) when 3D does. Both grids are planned here, so
# that this plan does not depend on step 1's outcome: 0, 0.2, 0.5, 0.8 for each (the zero is shared), seeds 1-3,
# preset=sweep_round2 (12 epochs, LR x0.1 at 9, 1024 points, the authors' augmentations) on data=synthetic_val3 (three
# validation squares, ~2.4x the queries of the standard one, as for the Optuna study; its test set is the
# standard benchmark's). The choice (minklocpp.reporting.procedure, docs/statistics.md "The paper's procedure"):
# the weight of step 1's grid with the highest mean over seeds 1-3 of the fused descriptor's best validation AR@1
# (results.json val_ar1_best), a tie going to the smaller weight; the test set plays no part. No claims: the
# outcome is a choice, which `make tables` prints with step 1's and the command of step 3.
#   python src/plan.py docs/results/procedure_sweep/plan.yaml [--jobs 2] [--commit] [--list]
# Budget: 21 runs of about 8 min of one core (a preset=sweep_round2 multimodal run), ~2.8 h of one core.
table: procedure_sweep
dataset: synthetic_val3
budget: sweep (preset=sweep_round2, data=synthetic_val3)
preset: sweep_round2
epochs: 12
seeds: [1, 2, 3]
arms:
  - row: "α = 0, β = 0"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.0 loss.beta=0.0 +ablation.table=procedure_sweep
    descriptive: true
    done: []
  - row: "α = 0.2, β = 0"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.2 loss.beta=0.0 +ablation.table=procedure_sweep
    descriptive: true
    done: []
  - row: "α = 0.5, β = 0"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.5 loss.beta=0.0 +ablation.table=procedure_sweep
    descriptive: true
    done: []
  - row: "α = 0.8, β = 0"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.8 loss.beta=0.0 +ablation.table=procedure_sweep
    descriptive: true
    done: []
  - row: "α = 0, β = 0.2"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.0 loss.beta=0.2 +ablation.table=procedure_sweep
    descriptive: true
    done: []
  - row: "α = 0, β = 0.5"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.0 loss.beta=0.5 +ablation.table=procedure_sweep
    descriptive: true
    done: []
  - row: "α = 0, β = 0.8"
    overrides: experiment=minklocpp preset=sweep_round2 data=synthetic_val3 loss.alpha=0.0 loss.beta=0.8 +ablation.table=procedure_sweep
    descriptive: true
    done: []
claims: []
