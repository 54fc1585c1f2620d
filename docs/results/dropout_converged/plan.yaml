# Modality dropout against the multi-head loss at the converged budget (issue 26), planned before its runs.
# Two remedies for a dominating modality: the paper's multi-head loss (alpha = 0.5, beta = 0: the cloud head has
# a loss term of its own) and MinkLoc++v2's modality dropout (CSIRO's M3GA-Wild recipe: in training each sample
# loses one modality, cloud or image uniformly, from the fused descriptor with probability 0.667;
# conf/modality_dropout/either.yaml, model.modality_dropout), alone (the fused loss only, alpha = beta = 0) and
# both together, seeds 1-5 each, preset=converged_round2 (60 epochs, LR x0.1 at 40, 1024 points, the authors'
# augmentations). The two rows without dropout are other plans' arms, trained once for both (from:):
# alpha = beta = 0 is loss_weights_converged's, alpha = 0.5, beta = 0 is modality_converged's RGB + 3D; src/plan.py
# records their seeds here when it archives them. The verdicts stay "pending" until every arm has every seed.
#   python src/plan.py docs/results/dropout_converged/plan.yaml [--jobs 2] [--commit] [--list]
# Budget: 10 runs of this plan, each about as long as a converged MinkLoc++ run (23-27 min of one core).
# Train longer (fixed 2026-12-20, after the first four runs of modality_converged and before any other run of
# these plans; the same rule for every arm and seed): a seed whose validation AR@1 gained more than 1 point over
# the last 20 % of its epochs is continued from its last checkpoint by 12 epochs at a time (LR x0.1 stays), until
# it meets the criterion or has trained 120 epochs (minklocpp.reporting.plans.Plateau; src/plan.py does it).
table: dropout_converged
dataset: synthetic
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: null
plateau: {points: 1.0, step: 12, max_epochs: 120}
seeds: [1, 2, 3, 4, 5]
arms:
  - row: "no dropout, α = 0, β = 0"
    overrides: experiment=minklocpp preset=converged_round2 loss.alpha=0.0 loss.beta=0.0 +ablation.table=loss_weights_converged
    from: {table: loss_weights_converged, row: "α = 0, β = 0"}
    done: []
  - row: "no dropout, α = 0.5, β = 0"
    overrides: experiment=minklocpp preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: RGB + 3D}
    done: [1]
  - row: "modality dropout 0.667 (cloud or image), α = 0, β = 0"
    overrides: experiment=minklocpp preset=converged_round2 loss.alpha=0.0 loss.beta=0.0 modality_dropout=either +ablation.table=dropout_converged
    done: []
  - row: "modality dropout 0.667 (cloud or image), α = 0.5, β = 0"
    overrides: experiment=minklocpp preset=converged_round2 modality_dropout=either +ablation.table=dropout_converged
    done: []
claims:
  - text: "modality dropout helps the fused loss alone: with α = β = 0, dropout beats no dropout"
  - text: "modality dropout with the fused loss alone (α = β = 0) beats the multi-head loss (α = 0.5, β = 0)"
  - text: "modality dropout on top of the multi-head loss (α = 0.5, β = 0) beats the multi-head loss alone"
