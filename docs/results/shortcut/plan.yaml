# The controlled dominating-modality experiment (synthetic_shortcut, preset=shortcut): the plan the verdicts
# of docs/results/claims.md are computed over. Written after the runs (issue 26); the sweep claims_shortcut
# named seeds 1-3 of both arms before it ran, and no seed was added.
table: loss_weights
dataset: synthetic_shortcut
budget: 10 epochs (preset=shortcut)
preset: shortcut
epochs: 10
seeds: [1, 2, 3]
arms:
  - row: α = 0, β = 0
    overrides: +sweep=claims_shortcut loss.alpha=0.0
    done: [1, 2, 3]
  - row: α = 0.5, β = 0
    overrides: +sweep=claims_shortcut loss.alpha=0.5
    done: [1, 2, 3]
claims:
  - text: "the multi-head loss helps: α = 0.5, β = 0 beats the fused loss alone (α = β = 0)"
  - text: "with the fused loss alone (α = β = 0) one modality dominates: fewer active triplets than the other on training data, more on validation data"
  - text: "with the fused loss alone (α = β = 0) the active-triplet gap names RGB as the dominating modality: its overfitting gap (val − train active triplets) exceeds 3D's"
