# The data module (loading, augmentation, batching); the benchmark is passed in by the task.
_target_: minklocpp.data.datamodule.PlaceRecognitionDataModule
use_cloud: ${modality.use_cloud}
use_image: ${modality.use_image}
# points stored per .bin (PointNetVLAD: 4096); null accepts any count
num_points: 4096
# a random subset of this many points is used (speed knob); null uses all
max_points: null
# voxel size in the [-1, 1] submap frame (0.01 -> ~200 voxels per axis)
quantization_step: 0.01
# null: the cube above. Voxels in metres or cylindrical cells for 360-degree sensors, on submaps stored on a
# metric scale (data=custom data.benchmark.pipeline.scale_m=<m>): minklocpp.data.quantize, e.g.
#   data.loader.quantizer='{_target_: minklocpp.data.quantize.CylindricalQuantizer, scale_m: 50, radial_m: 0.5, angular_deg: 1, height_m: 0.25}'
quantizer: null
# initial training batch size; the dynamic batch-size callback grows it
batch_size: 8
# training batches are filled this many elements of one place at a time: 2, pairs (the authors' sampler);
# more, an anchor and that many minus one of its positives (a ranking loss over several positives per anchor)
positives_per_place: 2
val_batch_size: 160
eval_batch_size: 32
num_workers: 0
pin_memory: false
# MB of memory for the element cache the training and validation loaders share across epochs (each submap
# read and each image decoded and resized once; the random subset, augmentation and normalisation stay per
# epoch, so batches are identical to uncached ones); 0: off. Each DataLoader worker fills its own copy.
cache_mb: 512
seed: ${seed}
# elements that fail to load: false stops with an error naming the file, true skips and counts them
skip_bad: false
# build missing tuples / evaluation sets (and the synthetic benchmark) on first use
prepare_if_missing: true
# training augmentation: the config group `augment` (authors | none) fills these in
cloud_augment: null
batch_augment: null
val_batch_augment: ${.batch_augment}
train_image_transform:
  _target_: minklocpp.data.transforms.ImageTransform
  size: null
  color_jitter: null
  erasing_p: 0.0
  erasing_scale: [0.1, 0.4]
eval_image_transform:
  _target_: minklocpp.data.transforms.ImageTransform
  size: ${..train_image_transform.size}
# training draws one of the N closest images of a submap (the code: 20; the paper says 15)...
train_image_choices: 20
# ...among those taken within +- this many seconds of the submap (null: any of the N). The authors'
# 20 frames at Oxford's 16 Hz span +-0.6 s; the validation tuples draw the same way (fixed seed)
train_image_window_s: null
