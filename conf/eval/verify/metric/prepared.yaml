# pointcloud_metric_20m.csv that data=custom and data=kitti write beside their submaps when they prepare (in
# data.prepared_dir, not the raw data.root):
#   python src/eval.py ckpt_path=<run> data=kitti data.root=... eval/verify=default eval/verify/metric=prepared
_target_: minklocpp.data.metric.MetricFiles
root: ${data.prepared_dir}
