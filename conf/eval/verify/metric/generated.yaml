# The synthetic town's true poses and normalisation, recomputed from its manifest and written beside its runs on first
# use (pointcloud_metric_20m.csv; the existing files stay as they are)
_target_: minklocpp.data.synthetic.metric.GeneratedMetric
root: ${data.root}
