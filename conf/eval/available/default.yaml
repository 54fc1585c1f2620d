# The degraded queries eval.py and baseline.py know (eval.corruptions names them), each with its severity
# (override e.g. eval.available.image_dark.factor=0.1)
image_missing: {_target_: minklocpp.evaluation.corruptions.ImageMissing}
image_black: {_target_: minklocpp.evaluation.corruptions.ImageBlack}
image_dark: {_target_: minklocpp.evaluation.corruptions.ImageDark, factor: 0.25, gamma: 1.5, noise: 4.0}
image_noise: {_target_: minklocpp.evaluation.corruptions.ImageNoise, sigma: 25.0}
image_blur: {_target_: minklocpp.evaluation.corruptions.ImageBlur, radius: 2.0}
cloud_missing: {_target_: minklocpp.evaluation.corruptions.CloudMissing}
point_dropout_25: {_target_: minklocpp.evaluation.corruptions.PointDropout, rate: 0.25}
point_dropout_50: {_target_: minklocpp.evaluation.corruptions.PointDropout, rate: 0.5}
point_dropout_75: {_target_: minklocpp.evaluation.corruptions.PointDropout, rate: 0.75}
point_noise: {_target_: minklocpp.evaluation.corruptions.PointNoise, sigma: 0.01}
occluding_block: {_target_: minklocpp.evaluation.corruptions.OccludingBlock, area: 0.2}
# the query cloud turned about its vertical axis (fixed yaw, or a seeded random yaw per query); the
# rotation table: eval.corruptions=[yaw_30,yaw_90,yaw_180,yaw_random]
yaw_30: {_target_: minklocpp.evaluation.corruptions.YawRotation, angle_deg: 30.0}
yaw_90: {_target_: minklocpp.evaluation.corruptions.YawRotation, angle_deg: 90.0}
yaw_180: {_target_: minklocpp.evaluation.corruptions.YawRotation, angle_deg: 180.0}
yaw_random: {_target_: minklocpp.evaluation.corruptions.YawRotation, angle_deg: null}
