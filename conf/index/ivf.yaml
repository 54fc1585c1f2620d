# approximate: inverted file, k-means cells (capped at N / 39), nprobe cells visited per query
_target_: minklocpp.localization.index.IVFIndex
nlist: 1024
nprobe: 16
