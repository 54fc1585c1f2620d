# Paper Tab. VI at 12 epochs: the plan the verdicts of docs/results/claims.md are computed over.
# Written after the runs (issue 26). claims_aggregation named seeds 1-3 before it ran; plain concatenation is the
# modality table's RGB + 3D model, whose seeds 4-8 were added for another claim. The plan is the first seeds
# every arm has, 1-3; concatenation seeds 4-8 are exploratory. The margin of the tie claim (the paper: 96.7 and
# 96.7) is stated here, after the runs.
table: aggregation
dataset: synthetic
budget: 12 epochs (preset=cpu)
preset: cpu
epochs: 12
seeds: [1, 2, 3]
arms:
  - {row: Concatenation, overrides: +sweep=claims_modality experiment=minklocpp, done: [1, 2, 3]}
  - {row: Concatenation + FC, overrides: +sweep=claims_aggregation fusion=concat_fc, done: [1, 2, 3]}
  - {row: Concatenation + MLP, overrides: +sweep=claims_aggregation fusion=concat_mlp, done: [1, 2, 3]}
  - {row: Addition, overrides: +sweep=claims_aggregation fusion=add, done: [1, 2, 3]}
  - {row: Addition + FC, overrides: +sweep=claims_aggregation fusion=add_fc, done: [1, 2, 3], descriptive: true}
  - {row: Addition + MLP, overrides: +sweep=claims_aggregation fusion=add_mlp, done: [1, 2, 3], descriptive: true}
claims:
  - text: "concatenation and addition are alike: within ±3 AR@1"
    margin: 3.0
  - text: an FC layer or an MLP after the concatenation does not help (it lowers AR@1)
