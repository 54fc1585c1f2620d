"""MinkLoc++: LiDAR and monocular image fusion for place recognition, as an experiment suite."""

__version__ = "0.1.0"

# OpenMP's wait policy is left to the user. Measured on this 2-core machine (benchmarks/train_throughput.py,
# CPU default, 2 threads): passive waiting cost 3.2x on an idle machine (18.1 vs 57.3 samples/s) while it
# helped when another process held a core; so the suite does not set it. A busy core is met with fewer
# threads instead: the default threads=auto uses the cores other processes leave free (minklocpp/training/threads.py).
