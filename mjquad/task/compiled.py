"""The task's per-step array math for NumPy batches in C (task_math.c, libmjquad_task*.so):
the closest guiding-path point in a search range and the depth pooling with the pooled rays'
world directions. Both give the NumPy expressions' numbers bit for bit; mjquad.task.step uses
them with NumPy unless asked for the array expressions (compiled=False). A missing library
raises mjquad.compiled.CompiledLibraryError naming the folder searched.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import numpy as np

from mjquad.compiled import library_function, load_library

_POINTER, _INT, _DOUBLE, _SIZE = ctypes.c_void_p, ctypes.c_int, ctypes.c_double, ctypes.c_ssize_t
_functions: dict = {}


def _function(name: str, argtypes):
    function = _functions.get(name)
    if function is None:
        library = load_library(Path(__file__).resolve().parent, "libmjquad_task*.so")
        function = library_function(library, name, argtypes, None)
        _functions[name] = function
    return function


def _float64(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)


def closest_point_on_paths(paths, path_id, points_m, arclength_range_m, velocity_mps=None,
                           direction_weight_m: float = 0.0):
    """closest_point_on_path(track_path(bank, path_id), points_m, xp=np, arclength_range_m,
    velocity_mps, direction_weight_m) for the bank's PathArrays `paths` (fields (P, S, ...)),
    path_id (N,) int, points_m (N, 3), the range (lo, hi), each (N,) or (), or None for the whole
    path, and velocity_mps (N, 3) (used where direction_weight_m > 0).
    Returns (point (N, 3), arclength (N,), distance (N,)), m."""
    points_m = _float64(points_m)
    count = points_m.shape[0]
    seg_start, seg_vec, seg_len, cum_len = (_float64(field) for field in (
        paths.seg_start, paths.seg_vec, paths.seg_len, paths.cum_len))
    num_paths, num_segments = seg_len.shape
    path_id = np.asarray(path_id)
    if (points_m.shape != (count, 3) or path_id.shape != (count,)
            or path_id.dtype.kind not in "iu" or num_segments < 1
            or (count and not (0 <= path_id.min() and path_id.max() < num_paths))):
        raise ValueError(f"closest_point_on_paths: {points_m.shape} points and path ids "
                         f"{path_id.shape} ({path_id.dtype}) for {num_paths} paths do not fit")
    path_id = np.ascontiguousarray(path_id, dtype=np.int32)
    lo = hi = None
    if arclength_range_m is not None:
        lo, hi = (np.ascontiguousarray(np.broadcast_to(np.asarray(bound, np.float64), (count,)))
                  for bound in arclength_range_m)
    velocity = None
    if direction_weight_m > 0:
        velocity = _float64(velocity_mps)
        if velocity.shape != (count, 3):
            raise ValueError(f"closest_point_on_paths: velocities {velocity.shape} do not fit "
                             f"{count} points")
    point = np.empty((count, 3))
    arclength = np.empty(count)
    distance = np.empty(count)
    closest = _function("mjq_closest_point_on_path",
                        [_POINTER] * 4 + [_INT, _POINTER, _SIZE] + [_POINTER] * 4 + [_DOUBLE]
                        + [_POINTER] * 3)
    closest(
        seg_start.ctypes.data, seg_vec.ctypes.data, seg_len.ctypes.data, cum_len.ctypes.data,
        num_segments, path_id.ctypes.data, count, points_m.ctypes.data,
        None if lo is None else lo.ctypes.data, None if hi is None else hi.ctypes.data,
        None if velocity is None else velocity.ctypes.data, float(direction_weight_m),
        point.ctypes.data, arclength.ctypes.data, distance.ctypes.data)
    return point, arclength, distance


def pool_depths_world(depths_m, block_rays, ray_directions_body, max_range_m: float, rotation):
    """pool_depths(depths_m (N, R), ray_directions_body (R, 3), max_range_m) for the blocks
    block_rays (B, K) int, and the pooled directions turned to the world by rotation (N, 3, 3)
    as np.sum(rotation[..., None, :, :] * directions[..., None, :], axis=-1).
    Returns (pooled (N, B) m, directions body (N, B, 3), directions world (N, B, 3))."""
    depths_m = _float64(depths_m)
    rotation = _float64(rotation)
    directions = _float64(ray_directions_body)
    block_rays = np.ascontiguousarray(block_rays, dtype=np.int32)
    count, num_rays = depths_m.shape
    num_blocks, block_size = block_rays.shape
    if (rotation.shape != (count, 3, 3) or directions.shape != (num_rays, 3)
            or block_rays.min() < 0 or block_rays.max() >= num_rays):
        raise ValueError(f"pool_depths_world: depths {depths_m.shape}, rotations "
                         f"{rotation.shape}, directions {directions.shape} do not fit")
    pooled = np.empty((count, num_blocks))
    body = np.empty((count, num_blocks, 3))
    world = np.empty((count, num_blocks, 3))
    _function("mjq_pool_depths", [_POINTER, _INT, _POINTER, _INT, _INT, _POINTER, _DOUBLE,
                                  _POINTER, _SIZE, _POINTER, _POINTER, _POINTER])(
        depths_m.ctypes.data, num_rays, block_rays.ctypes.data, num_blocks, block_size,
        directions.ctypes.data, float(max_range_m), rotation.ctypes.data, count,
        pooled.ctypes.data, body.ctypes.data, world.ctypes.data)
    return pooled, body, world
