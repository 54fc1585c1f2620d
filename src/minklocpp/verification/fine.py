"""Fine registration of two metric clouds from an initial guess, with small_gicp (GICP, Koide 2024), and the
fitness of the result: the inlier ratio and residual of the source points against the target.

``small_gicp`` was chosen by measurement (docs/verification.md): a 0.4 MB wheel with GICP and point-to-plane ICP in
C++, a few milliseconds per submap pair on one core. Registration runs in stages (:class:`GicpStage`), a wide
correspondence distance first (the coarse guess may be a few metres and degrees off), then a tight one; each stage
registers the source downsampled to its own voxel size onto the target at ``downsampling_m``, so a wide stage on a
sparse source is cheap, and a stage may end the registration early (a pair that cannot become a fit). The fitness is
always counted on the source at ``downsampling_m``, whatever the stages' voxels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from minklocpp.verification.se3 import is_rigid


@dataclass(frozen=True)
class GicpStage:
    """One registration stage.

    Attributes:
        correspondence_m: the largest source-target distance a correspondence may have.
        source_downsampling_m: voxel size of the source in this stage (None: the registration's ``downsampling_m``).
        max_iterations: at most; rotation_epsilon_deg, translation_epsilon_m: the stage stops when an update is
            smaller than both (small_gicp's defaults, 0.1 deg and 1 mm, stop 0.3 deg short on the real HDL-32E pair).
        must_converge: a stage that does not converge ends the registration, unconverged (no later stage).
        min_inlier_share: below this share of source points within ``correspondence_m`` after the stage, the
            registration ends there (a pair that cannot reach the verifier's inlier ratio; 0: never).
    """

    correspondence_m: float
    source_downsampling_m: float | None = None
    max_iterations: int = 15
    rotation_epsilon_deg: float = 0.01
    translation_epsilon_m: float = 1e-4
    must_converge: bool = False
    min_inlier_share: float = 0.0

    def __post_init__(self) -> None:
        if not (
            self.correspondence_m > 0
            and (self.source_downsampling_m is None or self.source_downsampling_m > 0)
            and int(self.max_iterations) >= 1
            and self.rotation_epsilon_deg > 0
            and self.translation_epsilon_m > 0
            and 0.0 <= self.min_inlier_share <= 1.0
        ):
            raise ValueError(
                "verify.fine.stages: correspondence_m, source_downsampling_m and the epsilons must be > 0, "
                f"max_iterations >= 1, min_inlier_share in [0, 1]; got {self}"
            )


def _default_stages() -> list[GicpStage]:
    """Wide (3 m, 8 iterations, loose stop) and a 2-iteration probe at 1 m that ends pairs with under 60 % of the
    source within 1 m (none of the seasons town's verified pairs had less), both on the source at 0.5 m; then tight
    (1 m, up to 15 iterations, tight stop) on the source at ``downsampling_m`` (at 0.5 m it never settles to the
    tight stop on the real HDL-32E pair). docs/verification.md has the measurement."""
    loose = {"rotation_epsilon_deg": 0.1, "translation_epsilon_m": 1e-3}
    return [
        GicpStage(3.0, 0.5, 8, min_inlier_share=0.5, **loose),
        GicpStage(1.0, 0.5, 2, min_inlier_share=0.6, **loose),
        GicpStage(1.0, None, 15),
    ]


@dataclass(eq=False)
class GicpCloud:
    """A metric cloud made ready for registration, each part computed on first use and kept (one database entry is
    the target of many queries, one query the source of its k candidates).

    Attributes:
        points: (N, 3) float64 metres.
        target: small_gicp's (cloud with covariances, KD-tree) at ``downsampling_m``.
        sources: voxel size -> small_gicp's cloud with covariances at that size (a stage's source).
        fitness: (M, 3) the cloud at ``downsampling_m``: the source points the inlier ratio counts.
    """

    points: np.ndarray
    target: tuple | None = None
    sources: dict = field(default_factory=dict)
    fitness: np.ndarray | None = None


@dataclass(frozen=True)
class FineResult:
    """``T_target_source`` (4, 4) after registration; ``converged`` (the library's flag for the last stage run),
    ``iterations`` (all stages), ``inlier_ratio`` (fraction of the source points at ``downsampling_m`` within
    ``inlier_m`` of a target point), ``rmse_m`` (over those inliers), ``num_source`` (those source points)."""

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
        downsampling_m: voxel size of the target, and of the source points the fitness counts.
        num_neighbors: neighbours for the covariance / normal estimates.
        stages: the :class:`GicpStage` run in order (dicts of its fields are accepted).
        inlier_m: the distance a source point counts as explained by the target.
        num_threads: small_gicp's threads (1: the one-core budget of the issue).
    """

    registration_type: str = "GICP"
    downsampling_m: float = 0.25
    num_neighbors: int = 10
    stages: list = field(default_factory=_default_stages)
    inlier_m: float = 0.5
    num_threads: int = 1

    def __post_init__(self) -> None:
        if self.registration_type not in ("GICP", "PLANE_ICP", "ICP"):
            raise ValueError(
                f"verify.fine.registration_type: {self.registration_type!r}; choose GICP, PLANE_ICP or ICP"
            )
        if not (self.downsampling_m > 0 and self.inlier_m > 0):
            raise ValueError("verify.fine: downsampling_m and inlier_m must be > 0")
        self.stages = [s if isinstance(s, GicpStage) else GicpStage(**dict(s)) for s in self.stages]
        if not self.stages:
            raise ValueError("verify.fine.stages: at least one stage")

    def prepare(self, points: np.ndarray) -> GicpCloud:
        """(N, 3) metres -> a :class:`GicpCloud` (its parts are computed when a registration first needs them)."""
        return GicpCloud(np.ascontiguousarray(np.asarray(points, dtype=np.float64)[:, :3]))

    def target_of(self, cloud: GicpCloud) -> tuple:
        """small_gicp's (downsampled cloud with covariances, KD-tree) of ``cloud`` as a target (cached)."""
        if cloud.target is None:
            import small_gicp

            cloud.target = small_gicp.preprocess_points(
                cloud.points,
                downsampling_resolution=self.downsampling_m,
                num_neighbors=self.num_neighbors,
                num_threads=self.num_threads,
            )
        return cloud.target

    def source_of(self, cloud: GicpCloud, voxel: float | None = None) -> object:
        """small_gicp's cloud with covariances of ``cloud`` at ``voxel`` metres (None: ``downsampling_m``), cached."""
        voxel = float(voxel or self.downsampling_m)
        if voxel not in cloud.sources:
            if voxel == self.downsampling_m:
                cloud.sources[voxel] = self.target_of(cloud)[0]
            else:
                import small_gicp

                cloud.sources[voxel], _ = small_gicp.preprocess_points(
                    cloud.points,
                    downsampling_resolution=voxel,
                    num_neighbors=self.num_neighbors,
                    num_threads=self.num_threads,
                )
        return cloud.sources[voxel]

    def fitness_of(self, cloud: GicpCloud) -> np.ndarray:
        """(M, 3) ``cloud`` at ``downsampling_m``: the source points the inlier ratio counts (cached)."""
        if cloud.fitness is None:
            if cloud.target is not None:
                down = cloud.target[0]
            else:
                import small_gicp

                down = small_gicp.voxelgrid_sampling(
                    small_gicp.PointCloud(cloud.points), self.downsampling_m, num_threads=self.num_threads
                )
            cloud.fitness = np.ascontiguousarray(down.points()[:, :3])
        return cloud.fitness

    def prepare_source(self, cloud: GicpCloud) -> None:
        """Compute now what ``cloud`` needs as a source: each stage's downsampled cloud and the fitness points."""
        for stage in self.stages:
            self.source_of(cloud, stage.source_downsampling_m)
        self.fitness_of(cloud)

    def align(self, source: np.ndarray | GicpCloud, target: np.ndarray | GicpCloud, init: np.ndarray) -> FineResult:
        """Register ``source`` onto ``target`` ((N, 3) arrays, or :meth:`prepare`'s clouds) from ``init``
        (``T_target_source`` guess, (4, 4))."""
        import small_gicp

        source = source if isinstance(source, GicpCloud) else self.prepare(source)
        tgt, tree = self.target_of(target if isinstance(target, GicpCloud) else self.prepare(target))
        fit = self.fitness_of(source)
        if len(fit) < 3 or int(tgt.size()) < 3:
            return FineResult(np.asarray(init, dtype=np.float64), False, 0, 0.0, float("inf"), len(fit))
        T = np.asarray(init, dtype=np.float64)
        iterations, converged = 0, False
        for stage in self.stages:
            src = self.source_of(source, stage.source_downsampling_m)
            res = small_gicp.align(
                tgt,
                src,
                tree,
                init_T_target_source=T,
                registration_type=self.registration_type,
                max_correspondence_distance=float(stage.correspondence_m),
                num_threads=self.num_threads,
                max_iterations=int(stage.max_iterations),
                rotation_epsilon=math.radians(stage.rotation_epsilon_deg),
                translation_epsilon=stage.translation_epsilon_m,
            )
            T, iterations, converged = (
                np.asarray(res.T_target_source),
                iterations + int(res.iterations),
                bool(res.converged),
            )
            if not is_rigid(T, 1e-4):
                return FineResult(T, False, iterations, 0.0, float("inf"), len(fit))
            if (stage.must_converge and not converged) or int(res.num_inliers) < stage.min_inlier_share * src.size():
                break  # this pair cannot become a fit: the later stages are not worth their time
        moved = fit @ T[:3, :3].T + T[:3, 3]
        _, sq = tree.batch_nearest_neighbor_search(np.ascontiguousarray(moved), num_threads=self.num_threads)
        d = np.sqrt(np.maximum(np.asarray(sq, dtype=np.float64).reshape(-1), 0.0))
        inl = d <= self.inlier_m
        rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("inf")
        return FineResult(T, converged, iterations, float(inl.mean()), rmse, len(fit))
