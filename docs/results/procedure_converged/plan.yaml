# The paper's procedure (Sec. III-B) at the converged budget (issue 26), planned before its runs; the rule of each
# step is fixed with this file (minklocpp.reporting.procedure, docs/statistics.md "The paper's procedure"):
#  1. diagnose: loss_weights_converged's alpha = beta = 0 runs, seeds 1-5: per seed RGB's overfitting gap minus
#     3D's (val - train active-triplet fraction, last epoch, diagnostics.json); RGB dominates when their mean is
#     > 0, else 3D;
#  2. tune the other modality's weight (alpha when RGB dominates, beta when 3D does; the dominating one's 0) on
#     validation: procedure_sweep/plan.yaml, the grid 0, 0.2, 0.5, 0.8, seeds 1-3 at preset=sweep; the weight with
#     the highest mean best validation AR@1 of the fused descriptor, a tie to the smaller weight;
#  3. train the chosen weights here at preset=converged, seeds 1-5, and compare them with the fused loss alone
#     (alpha = beta = 0) and with the paper's weights (alpha = 0.5, beta = 0): both other plans' arms (from:).
# Step 3's arm is appended below once step 2 has chosen, exactly as `make tables` prints it (docs/results/
# tables.md, "The paper's procedure"):
#   - row: "α = <a>, β = <b>"
#     overrides: experiment=minklocpp preset=converged_round2 loss.alpha=<a> loss.beta=<b> +ablation.table=procedure_converged
#     done: []
# `make tables` refuses any other arm, and one added before step 2 has chosen. If the choice is alpha = beta = 0
# or alpha = 0.5, beta = 0, nothing more is trained: the claim against that arm compares a row with itself and
# is not tested. Verdicts stay "pending" until the chosen arm has every seed.
#   python src/plan.py docs/results/procedure_converged/plan.yaml [--jobs 2] [--commit] [--list]
# Budget: 5 converged MinkLoc++ runs (23-27 min of one core each) after the 21 of step 2.
# Train longer (fixed 2026-12-20, after the first four runs of modality_converged and before any other run of
# these plans; the same rule for every arm and seed): a seed whose validation AR@1 gained more than 1 point over
# the last 20 % of its epochs is continued from its last checkpoint by 12 epochs at a time (LR x0.1 stays), until
# it meets the criterion or has trained 120 epochs (minklocpp.reporting.plans.Plateau; src/plan.py does it).
table: procedure_converged
dataset: synthetic
budget: converged (preset=converged_round2)
preset: converged_round2
epochs: null
plateau: {points: 1.0, step: 12, max_epochs: 120}
seeds: [1, 2, 3, 4, 5]
arms:
  - row: "α = 0, β = 0"
    overrides: experiment=minklocpp preset=converged_round2 loss.alpha=0.0 loss.beta=0.0 +ablation.table=loss_weights_converged
    from: {table: loss_weights_converged, row: "α = 0, β = 0"}
    done: []
  - row: "α = 0.5, β = 0"
    overrides: experiment=minklocpp preset=converged_round2 +ablation.table=modality_converged
    from: {table: modality_converged, row: RGB + 3D}
    done: [1]
claims:
  - text: "the paper's procedure (Sec. III-B) helps: the weights it chooses beat the fused loss alone (α = β = 0)"
  - text: "the weights the procedure chooses beat the paper's (α = 0.5, β = 0)"
