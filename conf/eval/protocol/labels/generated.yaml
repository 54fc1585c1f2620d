# The conditions of the synthetic traversals, from the dataset's manifest (synthetic.json); the database is the
# traversal the generator sampled densely (data=synthetic_seasons: reference_run), unless a run is named here.
_target_: minklocpp.data.conditions.GeneratedConditions
root: ${data.root}
reference: null
