# @package data.benchmark.images
# camera frames <run>/images/<stem>.png|.jpg
_target_: minklocpp.data.benchmark.ImageSource
folder: images
# how a frame's file name gives its time; null: as the scans' (data/scan_times)
times: null
suffixes: [.png, .jpg, .jpeg]
# a submap whose closest frame is further than this (s) has no image: an error
max_dt_s: 0.1
# frames listed per submap in the lidar->image index, closest first
num_images: 20
