"""Your own data, the library of the ``data=custom`` kind (:class:`minklocpp.data.benchmark.CustomBenchmark`,
which turns a folder of scans, a pose file and optional images into the prepared PointNetVLAD layout):

* :mod:`.readers`: scan files (``.bin``, ``.pcd``, ``.ply``, ``.npy``), pose files (CSV, TUM,
  KITTI), scan and image timestamps;
* :mod:`.submaps`: scans -> submaps (single scans or accumulated over a distance) and the cloud
  pipeline (crop, ground removal, downsampling, normalisation);
* :mod:`.splits`: training / validation / test areas and how an evaluation set is organised (by
  traversal or by time);
* :mod:`.staging`: the folder a prepare builds the submaps in, and the removal of a killed prepare's leftovers.
"""
