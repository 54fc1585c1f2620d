# A pushbroom LiDAR as dense as Oxford's (issue 31), for the generator (a data config's defaults:
# `- synthetic_lidar@generator: dense`). The standard sensor (64 beams per side, a scan line every 0.3 m) leaves
# a median 3,246 distinct points in the standard town's written submaps and 84 % of them padded with duplicates;
# this one has 192 beams per side over the same 104 degrees (0.54 degrees apart: the LMS-151's 0.5) and a scan line
# every 0.1 m (50 Hz at 5 m/s), 9 times the rays, and refills what the [-1, 1] box drops from the submap's own
# returns (distinct_points), so >= 95 % of the submaps hold 4,096 distinct non-ground points (the generation
# prints the count; docs/generalisation.md).
lidar:
  beams_per_side: 192
  scan_spacing_m: 0.1
distinct_points: true
