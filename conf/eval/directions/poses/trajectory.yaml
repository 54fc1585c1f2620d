# Data without headings (the authors' pickles, Oxford CSVs): the evaluation set's positions, and as heading the
# direction of travel between the run's submaps before and after each one, at least min_step_m apart
_target_: minklocpp.data.conditions.TrajectoryHeadings
min_step_m: 1.0
