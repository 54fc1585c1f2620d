# The synthetic benchmark with the image shortcut (the controlled dominating-modality experiment,
# preset=shortcut): place-identifying luminous murals on the façades of the training area only, invisible
# to the LiDAR; no frame within shortcut_margin_m of a test or validation square shows one. Its own name and
# folder, so report.py never pools these runs (or their baselines) with the standard benchmark's.
#   python src/baseline.py -m baseline=bev_grid,scan_context,tiny_image,hog,fused data=synthetic_shortcut
defaults:
  - synthetic
  - _self_

name: synthetic_shortcut
root: ${paths.data_dir}/synthetic_shortcut
generator:
  image_shortcut: true
