"""Signed distance to each environment's own obstacles, and the furthest visible guiding-path
point past them, in C: the CPU task's fast paths for the procedural worlds (the C code is in
mjquad/sdf/, built into libmjquad_sdf with the grid's lookups).

Trunks (mjquad.task.obstacles.TrunkSet, MjQuad-ForestRandom-v0, trunk_sight.c):
`trunks_sdf_compiled` gives trunks_sdf's numbers bit for bit and `trunks_furthest_visible_point`
the point that mjquad.track.geometry.furthest_visible_point picks with that SDF. Obstacles of
any pose (mjquad.task.mixed_obstacles.ObstacleSet, MjQuad-MixedRandom, obstacle_sight.c):
`obstacles_sdf_compiled` and `obstacles_furthest_visible_point`, the same for obstacles_sdf.
tests/test_procedural_compiled.py compares them with the NumPy expressions. All take NumPy
float64 arrays and raise mjquad.sdf.compiled.SdfLibraryError naming the file when the library
is missing.
"""

from __future__ import annotations

import ctypes

import numpy as np

from mjquad.sdf.compiled import sdf_function
from mjquad.task.mixed_obstacles import ObstacleSet, c_arrays
from mjquad.task.obstacles import TrunkSet

# Fewer viewers than this per thread are not worth starting a thread for (~20 us).
_MIN_VIEWERS_PER_THREAD = 64
_POINTER, _INT, _DOUBLE, _SIZE = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_ssize_t


def _trunk_arrays(trunks: TrunkSet):
    """(xy (T, M, 2), radius (T, M)) as C-ordered float64 (no copy for a trunk_set's arrays),
    and the axis height (m)."""
    xy = np.ascontiguousarray(trunks.xy_m, dtype=np.float64)
    radius = np.ascontiguousarray(trunks.radius_m, dtype=np.float64)
    if xy.ndim != 3 or xy.shape[2] != 2 or radius.shape != xy.shape[:2]:
        raise ValueError(f"trunks must hold xy_m (T, M, 2) and radius_m (T, M), got {xy.shape} "
                         f"and {radius.shape}")
    return xy, radius, float(trunks.height_m)


def _track_ids(track_id, count: int, num_tracks: int) -> np.ndarray:
    track_id = np.asarray(track_id)
    if track_id.shape != (count,) or track_id.dtype.kind not in "iu" or (count and not (
            0 <= track_id.min() and track_id.max() < num_tracks)):
        raise ValueError(f"track_id must be {count} integer ids in [0, {num_tracks}), got "
                         f"{track_id.tolist()[:8]} ({track_id.dtype})")
    return np.ascontiguousarray(track_id, dtype=np.int32)


def trunks_sdf_compiled(trunks: TrunkSet, track_id, points) -> np.ndarray:
    """trunks_sdf (m) of points (N, ..., 3) float64 to the ground and env n's track's trunks."""
    xy, radius, height_m = _trunk_arrays(trunks)
    points = np.ascontiguousarray(points, dtype=np.float64)
    lead = points.shape[:-1]
    if points.ndim < 2 or points.shape[-1] != 3:
        raise ValueError(f"points must be (N, ..., 3), got {points.shape}")
    count = lead[0]
    per_env = int(np.prod(lead[1:], dtype=np.int64))
    track_id = _track_ids(track_id, count, radius.shape[0])
    out = np.empty(lead, dtype=np.float64)
    function = sdf_function("mjq_trunks_sdf", [_POINTER, _POINTER, _INT, _DOUBLE, _POINTER,
                                               _SIZE, _INT, _POINTER, _POINTER])
    function(xy.ctypes.data, radius.ctypes.data, radius.shape[1], height_m,
             track_id.ctypes.data, count, per_env, points.ctypes.data, out.ctypes.data)
    return out


def trunks_furthest_visible_point(trunks: TrunkSet, paths, track_id, viewers_m, arclength_m,
                                  clearance_m: float, step_m: float, num_targets: int,
                                  num_samples: int, nthread: int = 1) -> np.ndarray:
    """The furthest visible guiding-path point (N, 3) m of each viewer (N, 3) on its track's
    path (paths: PathArrays of the bank, one path per track), from arclength_m (N,) on: the
    targets at arclength_m + k step_m (k < num_targets, clipped to the path), target k >= 1
    blocked where one of the num_samples points of its line of sight comes closer than
    clearance_m to the track's trunks or the ground (as
    mjquad.sdf.grid.furthest_visible_point_compiled, against trunks instead of a grid). Runs on
    up to nthread threads."""
    xy, radius, height_m = _trunk_arrays(trunks)
    function = sdf_function("mjq_trunks_furthest_visible_point",
                            [_POINTER, _POINTER, _INT, _DOUBLE] + _WALK_ARGTYPES, _INT)
    return _walk(function, (xy.ctypes.data, radius.ctypes.data, radius.shape[1], height_m),
                 radius.shape[0], paths, track_id, viewers_m, arclength_m, clearance_m, step_m,
                 num_targets, num_samples, nthread)


# track_id, viewers, arclength, the path's 4 arrays, nseg, nview, step, ntarget, nsample,
# clearance, out, nthread
_WALK_ARGTYPES = [_POINTER] * 7 + [_INT, _SIZE, _DOUBLE, _INT, _INT, _DOUBLE, _POINTER, _INT]


def _walk(function, world_args, num_tracks, paths, track_id, viewers_m, arclength_m,
          clearance_m, step_m, num_targets, num_samples, nthread):
    viewers_m, arclength_m, seg_start, seg_vec, seg_len, cum_len = (
        np.ascontiguousarray(a, dtype=np.float64) for a in (
            viewers_m, arclength_m, paths.seg_start, paths.seg_vec, paths.seg_len, paths.cum_len))
    count = viewers_m.shape[0] if viewers_m.ndim == 2 else -1
    num_paths, num_segments = seg_len.shape if seg_len.ndim == 2 else (0, 0)
    if (viewers_m.shape != (count, 3) or arclength_m.shape != (count,)
            or num_paths != num_tracks or seg_start.shape != (num_paths, num_segments, 3)
            or seg_vec.shape != seg_start.shape or cum_len.shape != (num_paths, num_segments + 1)
            or num_segments < 1 or num_targets < 1 or num_samples < 1):
        raise ValueError(f"furthest visible point: viewers {viewers_m.shape}, arclengths "
                         f"{arclength_m.shape}, {num_tracks} tracks' obstacles and paths "
                         f"{seg_start.shape} do not fit")
    track_id = _track_ids(track_id, count, num_paths)
    out = np.empty((count, 3), dtype=np.float64)
    failed = function(*world_args, track_id.ctypes.data, viewers_m.ctypes.data,
                      arclength_m.ctypes.data, seg_start.ctypes.data, seg_vec.ctypes.data,
                      seg_len.ctypes.data, cum_len.ctypes.data, num_segments, count,
                      float(step_m), int(num_targets), int(num_samples), float(clearance_m),
                      out.ctypes.data, max(1, min(int(nthread), count // _MIN_VIEWERS_PER_THREAD)))
    if failed:
        raise MemoryError("out of memory for the line-of-sight walk")
    return out


def _obstacle_arrays(obstacles: ObstacleSet):
    arrays = c_arrays(obstacles)
    start, end, radius, centre, half, cos_sin, ceiling = arrays
    world_args = (start.ctypes.data, end.ctypes.data, radius.ctypes.data, radius.shape[1],
                  centre.ctypes.data, half.ctypes.data, cos_sin.ctypes.data, half.shape[1],
                  ceiling.ctypes.data)
    return arrays, world_args, radius.shape[0]


_OBSTACLE_ARGTYPES = [_POINTER] * 3 + [_INT] + [_POINTER] * 3 + [_INT, _POINTER]


def obstacles_sdf_compiled(obstacles: ObstacleSet, track_id, points) -> np.ndarray:
    """obstacles_sdf (m) of points (N, ..., 3) float64 to env n's track's capsules, boxes,
    ground and ceiling."""
    arrays, world_args, num_tracks = _obstacle_arrays(obstacles)
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim < 2 or points.shape[-1] != 3:
        raise ValueError(f"points must be (N, ..., 3), got {points.shape}")
    lead = points.shape[:-1]
    count = lead[0]
    track_id = _track_ids(track_id, count, num_tracks)
    out = np.empty(lead, dtype=np.float64)
    function = sdf_function("mjq_obstacles_sdf",
                            _OBSTACLE_ARGTYPES + [_POINTER, _SIZE, _INT, _POINTER, _POINTER])
    function(*world_args, track_id.ctypes.data, count, int(np.prod(lead[1:], dtype=np.int64)),
             points.ctypes.data, out.ctypes.data)
    return out


def obstacles_furthest_visible_point(obstacles: ObstacleSet, paths, track_id, viewers_m,
                                     arclength_m, clearance_m: float, step_m: float,
                                     num_targets: int, num_samples: int,
                                     nthread: int = 1) -> np.ndarray:
    """trunks_furthest_visible_point against each track's obstacles, ground and ceiling."""
    arrays, world_args, num_tracks = _obstacle_arrays(obstacles)
    function = sdf_function("mjq_obstacles_furthest_visible_point",
                            _OBSTACLE_ARGTYPES + _WALK_ARGTYPES, _INT)
    return _walk(function, world_args, num_tracks, paths, track_id, viewers_m, arclength_m,
                 clearance_m, step_m, num_targets, num_samples, nthread)
