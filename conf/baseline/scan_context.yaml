# Scan Context (Kim & Kim, IROS 2018): max height per (ring, sector), ring-key candidates, column-shift distance
name: scan_context
descriptor:
  _target_: minklocpp.baselines.ScanContext
  rings: 20
  sectors: 60
  max_radius: 1.0
  num_candidates: 10
# tried on the validation set when tune=true (every combination)
grid:
  rings: [10, 20, 40]
  sectors: [30, 60, 120]
  max_radius: [0.8, 1.0, 1.4]
  num_candidates: [10, 25]
