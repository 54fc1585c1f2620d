# Paper Tab. III at 12 epochs: the plan the verdicts of docs/results/claims.md are computed over.
# Written after the runs (issue 26): these runs were not planned. claims_loss_weights ran seeds 1-3 of
# alpha = beta = 0; seeds 4-6 (claims_loss_weights_more) and 7-8 were added while the dominating-modality
# diagnostic was not resolved. The alpha = 0.5 row is the modality table's RGB + 3D model (report.shared_rows),
# whose seeds 4-8 were added for another claim. The plan is the first seeds every arm has, 1-8.
table: loss_weights
dataset: synthetic
budget: 12 epochs (preset=cpu)
preset: cpu
epochs: 12
seeds: [1, 2, 3, 4, 5, 6, 7, 8]
arms:
  - row: α = 0, β = 0
    overrides: +sweep=claims_loss_weights
    done: [1, 2, 3, 4, 5, 6, 7, 8]
  - row: α = 0.5, β = 0
    overrides: +sweep=claims_modality experiment=minklocpp (the modality table's RGB + 3D runs)
    done: [1, 2, 3, 4, 5, 6, 7, 8]
claims:
  - text: "the multi-head loss helps: α = 0.5, β = 0 beats the fused loss alone (α = β = 0)"
  - text: "with the fused loss alone (α = β = 0) one modality dominates: fewer active triplets than the other on training data, more on validation data"
  - text: "with the fused loss alone (α = β = 0) the active-triplet gap names RGB as the dominating modality: its overfitting gap (val − train active triplets) exceeds 3D's"
