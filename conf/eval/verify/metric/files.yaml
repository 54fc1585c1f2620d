# pointcloud_metric_20m.csv beside each run's locations (timestamp, pose, centroid, metres_per_unit, negated)
_target_: minklocpp.data.metric.MetricFiles
root: ${data.root}
