# No metric frame (the authors' normalised Oxford submaps): a stated nominal scale, the centroid at the origin and
# the heading of travel; the poses and errors are in nominal metres only
_target_: minklocpp.data.metric.NominalMetric
metres_per_unit: 20.0
negated: true
