# approximate: HNSW graph
_target_: minklocpp.localization.index.HNSWIndex
m: 32
ef_construction: 80
ef_search: 64
