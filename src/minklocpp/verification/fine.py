"""Fine registration of two metric clouds from an initial guess, with small_gicp (GICP, Koide 2024), and the
fitness of the result: the inlier ratio and residual of the source points against the target.

``small_gicp`` was chosen by measurement (docs/verification.md): a 0.4 MB wheel with GICP and point-to-plane ICP in
C++, a few milliseconds per submap pair on one core. Registration runs in two stages, a wide correspondence
distance first (the coarse guess may be a few metres and degrees off), then a tight one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from minklocpp.verification.se3 import is_rigid


@dataclass(frozen=True)
class FineResult:
    """``T_target_source`` (4, 4) after registration; ``converged`` (the library's flag for the last stage),
    ``iterations`` (both stages), ``inlier_ratio`` (fraction of the downsampled source points within
    ``inlier_m`` of a target point), ``rmse_m`` (over those inliers), ``num_source`` (downsampled source points)."""

    T_target_source: np.ndarray
    converged: bool
    iterations: int
    inlier_ratio: float
    rmse_m: float
    num_source: int


@dataclass
class SmallGicp:
    """small_gicp registration (module docstring).

    Attributes:
        registration_type: 'GICP', 'PLANE_ICP' or 'ICP' (small_gicp's names).
        downsampling_m: voxel size the clouds are downsampled to before registration.
        num_neighbors: neighbours for the covariance / normal estimates.
        coarse_correspondence_m, max_correspondence_m: correspondence distances of the two stages.
        max_iterations: per stage; rotation_epsilon_deg, translation_epsilon_m: a stage stops when an update is
            smaller than both (small_gicp's defaults, 0.1 deg and 1 mm, stop 0.3 deg short on the real HDL-32E pair).
        early_exit_ratio: below this share of source points within ``coarse_correspondence_m`` after the first
            stage, the second is skipped (a pair that cannot reach the verifier's inlier ratio; 0: never).
        inlier_m: the distance a source point counts as explained by the target.
        num_threads: small_gicp's threads (1: the one-core budget of the issue).
    """

    registration_type: str = "GICP"
    downsampling_m: float = 0.25
    num_neighbors: int = 10
    coarse_correspondence_m: float = 3.0
    max_correspondence_m: float = 1.0
    max_iterations: int = 15
    rotation_epsilon_deg: float = 0.01
    translation_epsilon_m: float = 1e-4
    inlier_m: float = 0.5
    early_exit_ratio: float = 0.5
    num_threads: int = 1

    def __post_init__(self) -> None:
        if self.registration_type not in ("GICP", "PLANE_ICP", "ICP"):
            raise ValueError(
                f"verify.fine.registration_type: {self.registration_type!r}; choose GICP, PLANE_ICP or ICP"
            )
        if not (
            self.downsampling_m > 0
            and self.max_correspondence_m > 0
            and self.coarse_correspondence_m > 0
            and self.inlier_m > 0
        ):
            raise ValueError(
                "verify.fine: downsampling_m, coarse_correspondence_m, max_correspondence_m and inlier_m must be > 0"
            )

    def prepare(self, points: np.ndarray) -> tuple:
        """(N, 3) metres -> small_gicp's (downsampled cloud with covariances, KD-tree); reusable across pairs."""
        import small_gicp

        pts = np.ascontiguousarray(np.asarray(points, dtype=np.float64)[:, :3])
        return small_gicp.preprocess_points(
            pts,
            downsampling_resolution=self.downsampling_m,
            num_neighbors=self.num_neighbors,
            num_threads=self.num_threads,
        )

    def align(self, source: np.ndarray | tuple, target: np.ndarray | tuple, init: np.ndarray) -> FineResult:
        """Register ``source`` onto ``target`` ((N, 3) arrays, or the tuples of :meth:`prepare`) from ``init``
        (``T_target_source`` guess, (4, 4))."""
        import small_gicp

        src, _ = source if isinstance(source, tuple) else self.prepare(source)
        tgt, tree = target if isinstance(target, tuple) else self.prepare(target)
        n_src = int(src.size())
        if n_src < 3 or int(tgt.size()) < 3:
            return FineResult(np.asarray(init, dtype=np.float64), False, 0, 0.0, float("inf"), n_src)
        T = np.asarray(init, dtype=np.float64)
        iterations, converged = 0, False
        for dist in (self.coarse_correspondence_m, self.max_correspondence_m):
            res = small_gicp.align(
                tgt,
                src,
                tree,
                init_T_target_source=T,
                registration_type=self.registration_type,
                max_correspondence_distance=float(dist),
                num_threads=self.num_threads,
                max_iterations=self.max_iterations,
                rotation_epsilon=math.radians(self.rotation_epsilon_deg),
                translation_epsilon=self.translation_epsilon_m,
            )
            T, iterations, converged = (
                np.asarray(res.T_target_source),
                iterations + int(res.iterations),
                bool(res.converged),
            )
            if not is_rigid(T, 1e-4):
                return FineResult(T, False, iterations, 0.0, float("inf"), n_src)
            if dist == self.coarse_correspondence_m and int(res.num_inliers) < self.early_exit_ratio * n_src:
                break  # too little of the source within the wide distance: the tight stage cannot make it a fit
        moved = src.points()[:, :3] @ T[:3, :3].T + T[:3, 3]
        _, sq = tree.batch_nearest_neighbor_search(np.ascontiguousarray(moved), num_threads=self.num_threads)
        d = np.sqrt(np.maximum(np.asarray(sq, dtype=np.float64).reshape(-1), 0.0))
        inl = d <= self.inlier_m
        rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("inf")
        return FineResult(T, converged, iterations, float(inl.mean()), rmse, n_src)
