# The generator's true poses (pointcloud_poses_20m.csv beside each run's locations: write_poses: true)
_target_: minklocpp.data.conditions.PoseFiles
root: ${data.root}
