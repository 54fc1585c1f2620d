# Paper Tab. III at the converged budget (issue 26), planned before its runs: the paper's claim (alpha = 0.5,
# beta = 0 against the fused loss alone, alpha = beta = 0), seeds 1-5 each, preset=converged; alpha = 0.2 and
# 0.8 (beta = 0) as descriptive rows with seeds 1-3 (in no claim). The alpha = 0.5 row is the RGB + 3D arm of
# modality_converged (one model in the paper's Tab. III and IV; report.shared_rows takes it when the setups
# match), so it is not trained twice. Verdicts stay "pending" until every arm has every planned seed.
# src/plan.py trains, archives and records them (python src/plan.py docs/results/loss_weights_converged/plan.yaml;
# --list prints each run's command); the alpha = 0.5 arm is recorded when modality_converged archives a run.
# Train longer (fixed 2026-12-20, after the first four runs of modality_converged and before any other run of
# these plans; the same rule for every arm and seed): a seed whose validation AR@1 gained more than 1 point over
# the last 20 % of its epochs is continued from its last checkpoint by 12 epochs at a time (LR x0.1 stays), until
# it meets the criterion or has trained 120 epochs (minklocpp.reporting.plans.Plateau; src/plan.py does it).
table: loss_weights_converged
dataset: synthetic
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: null
plateau: {points: 1.0, step: 12, max_epochs: 120}
seeds: [1, 2, 3, 4, 5]
arms:
  - row: α = 0, β = 0
    overrides: experiment=minklocpp preset=converged_round2 loss.alpha=0.0 loss.beta=0.0 +ablation.table=loss_weights_converged
    done: []
  - row: α = 0.5, β = 0
    overrides: experiment=minklocpp preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: RGB + 3D}
    done: [1]
  - row: α = 0.2, β = 0
    overrides: experiment=minklocpp preset=converged_round2 loss.alpha=0.2 loss.beta=0.0 +ablation.table=loss_weights_converged
    seeds: [1, 2, 3]
    descriptive: true
    done: []
  - row: α = 0.8, β = 0
    overrides: experiment=minklocpp preset=converged_round2 loss.alpha=0.8 loss.beta=0.0 +ablation.table=loss_weights_converged
    seeds: [1, 2, 3]
    descriptive: true
    done: []
claims:
  - text: "the multi-head loss helps: α = 0.5, β = 0 beats the fused loss alone (α = β = 0)"
  - text: "with the fused loss alone (α = β = 0) one modality dominates: fewer active triplets than the other on training data, more on validation data"
  - text: "with the fused loss alone (α = β = 0) the active-triplet gap names RGB as the dominating modality: its overfitting gap (val − train active triplets) exceeds 3D's"
