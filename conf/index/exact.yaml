# exhaustive L2 search (the evaluation protocol's retrieval)
_target_: minklocpp.localization.index.ExactIndex
