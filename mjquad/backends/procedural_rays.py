"""Depth rays against each environment's own obstacles, in C: the CPU backend's casters for the
procedural worlds, whose obstacles change with the track.

`TrunkRayCaster(trunks, max_range_m, nthread)` holds a bank's mjquad.task.obstacles.TrunkSet
(MjQuad-ForestRandom-v0, trunk_rays.c), `ObstacleRayCaster(obstacles, ...)` an
mjquad.task.mixed_obstacles.ObstacleSet (MjQuad-MixedRandom, obstacle_rays.c), as C arrays;
`cast_body(track_id, origins, rotations, body_directions)` (or `cast` with world directions)
casts the rays of N environments, each against the obstacles of its track, the ground (and the
ceiling), in one call with the GIL released, split over `nthread` threads. The numbers are
those of the NumPy references mjquad.backends.trunk_rays.cast_trunk_rays and
obstacle_rays.cast_obstacle_rays (MuJoCo's ray-geom functions): the same bits on the same world
directions (tests/test_procedural_compiled.py); a ray whose nearest hit lies beyond
max_range_m, or that hits nothing, reads -1.
"""

from __future__ import annotations

import numpy as np

from mjquad.backends.cpu_library import cpu_library
from mjquad.task.mixed_obstacles import ObstacleSet, c_arrays
from mjquad.task.obstacles import TrunkSet


class _PerTrackRayCaster:
    """Shared checks and calls; subclasses set num_tracks and _call(track_id, ...)."""

    num_tracks: int

    def __init__(self, max_range_m: float, nthread: int):
        if not (np.isfinite(max_range_m) and max_range_m > 0):
            raise ValueError(f"max_range_m must be a positive number, got {max_range_m!r}")
        self._library = cpu_library()
        self.max_range_m = float(max_range_m)
        self.nthread = max(1, int(nthread))

    def cast(self, track_id, origins_m, directions_world) -> np.ndarray:
        """Distances (N, R) (m, -1 beyond max_range_m or no hit) of rays from origins (N, 3)
        along unit world directions (N, R, 3), env n against the trunks of track track_id[n]."""
        origins = _float64(origins_m)
        directions = _float64(directions_world)
        num_envs = origins.shape[0] if origins.ndim == 2 else -1
        if origins.shape != (num_envs, 3) or directions.ndim != 3 or \
                directions.shape[0] != num_envs or directions.shape[2] != 3:
            raise ValueError(f"origins must be (N, 3) and directions (N, R, 3), got "
                             f"{origins.shape} and {directions.shape}")
        return self._cast(track_id, origins, directions, None, directions.shape[1])

    def cast_body(self, track_id, origins_m, rotations, directions_body) -> np.ndarray:
        """As cast, for the same unit body-frame directions (R, 3) in every environment, turned
        to the world by each environment's rotation matrix (N, 3, 3) (body to world)."""
        origins = _float64(origins_m)
        rotations = _float64(rotations)
        directions = _float64(directions_body)
        num_envs = origins.shape[0] if origins.ndim == 2 else -1
        if origins.shape != (num_envs, 3) or rotations.shape != (num_envs, 3, 3) or \
                directions.ndim != 2 or directions.shape[1] != 3:
            raise ValueError(f"origins must be (N, 3), rotations (N, 3, 3) and directions (R, 3), "
                             f"got {origins.shape}, {rotations.shape} and {directions.shape}")
        return self._cast(track_id, origins, directions, rotations, directions.shape[0])

    def _cast(self, track_id, origins, directions, rotations, num_rays):
        num_envs = origins.shape[0]
        track_id = np.ascontiguousarray(track_id, dtype=np.int32)
        if track_id.shape != (num_envs,) or (num_envs and not (
                0 <= track_id.min() and track_id.max() < self.num_tracks)):
            raise ValueError(f"track_id must be {num_envs} ids in [0, {self.num_tracks}), got "
                             f"{np.asarray(track_id).tolist()[:8]}")
        dist = np.empty((num_envs, num_rays), dtype=np.float64)
        status = self._call(track_id.ctypes.data, num_envs, num_rays, origins.ctypes.data,
                            directions.ctypes.data,
                            None if rotations is None else rotations.ctypes.data,
                            self.max_range_m, dist.ctypes.data, self.nthread)
        if status != 0:
            raise MemoryError(f"{type(self).__name__}: out of memory for the rays")
        return dist


class TrunkRayCaster(_PerTrackRayCaster):
    """Rays of many environments against the trunks of their tracks (a TrunkSet of T tracks)
    and the ground. max_range_m: hits beyond it read -1; nthread: threads per call (>= 1)."""

    def __init__(self, trunks: TrunkSet, max_range_m: float, nthread: int = 1):
        super().__init__(max_range_m, nthread)
        self._xy = np.ascontiguousarray(trunks.xy_m, dtype=np.float64)  # (T, M, 2)
        self._radius = np.ascontiguousarray(trunks.radius_m, dtype=np.float64)  # (T, M)
        if self._xy.ndim != 3 or self._xy.shape[2] != 2 or \
                self._radius.shape != self._xy.shape[:2]:
            raise ValueError(f"trunks must hold xy_m (T, M, 2) and radius_m (T, M), got "
                             f"{self._xy.shape} and {self._radius.shape}")
        self._height_m = float(trunks.height_m)
        self.num_tracks, self.max_trunks = self._radius.shape

    def _call(self, *args):
        return self._library.mjq_cast_trunk_rays(self._xy.ctypes.data, self._radius.ctypes.data,
                                                 self.max_trunks, self._height_m, *args)


class ObstacleRayCaster(_PerTrackRayCaster):
    """Rays of many environments against the obstacles of their tracks (an ObstacleSet of T
    tracks: capsules, boxes, a ceiling), the ground and the ceiling. max_range_m, nthread: as
    TrunkRayCaster."""

    def __init__(self, obstacles: ObstacleSet, max_range_m: float, nthread: int = 1):
        super().__init__(max_range_m, nthread)
        self._arrays = c_arrays(obstacles)
        self.num_tracks = self._arrays[-1].shape[0]

    def _call(self, *args):
        start, end, radius, centre, half, cos_sin, ceiling = self._arrays
        return self._library.mjq_cast_obstacle_rays(
            start.ctypes.data, end.ctypes.data, radius.ctypes.data, radius.shape[1],
            centre.ctypes.data, half.ctypes.data, cos_sin.ctypes.data, half.shape[1],
            ceiling.ctypes.data, *args)


def _float64(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)
