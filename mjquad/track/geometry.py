"""Guiding-path and waypoint geometry, written once for NumPy and jax.numpy.

Every function takes the array module `xp` (``numpy`` or ``jax.numpy``), accepts any number of
leading batch dimensions on the query points, has no data-dependent Python control flow (so it
jits and vmaps), and returns arrays of the input's floating dtype. Distances are in metres.

A guiding path is a 3D polyline given by its vertices (P, 3). `path_arrays` precomputes the
per-segment quantities once; the path arrays may themselves carry leading batch dimensions
(one path per environment, padded to a common vertex count with `pad_path`) as long as they
broadcast against the query points.
"""

import math
from typing import Callable, NamedTuple

import numpy as np


class PathArrays(NamedTuple):
    """A polyline and its per-segment quantities (S = P - 1 segments). A pytree in JAX."""

    points: object  # (..., P, 3) vertices, m
    seg_start: object  # (..., S, 3) first vertex of each segment, m
    seg_vec: object  # (..., S, 3) segment end minus start, m
    seg_len: object  # (..., S) segment lengths, m
    cum_len: object  # (..., P) arclength of each vertex from the path start, m


def path_arrays(points, xp=np) -> PathArrays:
    """Precompute segment data of the polyline `points` (..., P, 3), P >= 2.

    Zero-length segments (repeated vertices, e.g. from `pad_path`) are allowed.
    """
    points = xp.asarray(points)
    if points.ndim < 2 or points.shape[-1] != 3 or points.shape[-2] < 2:
        raise ValueError(f"path points must have shape (..., P>=2, 3), got {points.shape}")
    seg_start = points[..., :-1, :]  # (..., S, 3)
    seg_vec = points[..., 1:, :] - seg_start  # (..., S, 3)
    seg_len = xp.linalg.norm(seg_vec, axis=-1)  # (..., S)
    zero = xp.zeros(seg_len.shape[:-1] + (1,), dtype=seg_len.dtype)
    cum_len = xp.concatenate([zero, xp.cumsum(seg_len, axis=-1)], axis=-1)  # (..., P)
    return PathArrays(points, seg_start, seg_vec, seg_len, cum_len)


def pad_path(points, num_points: int) -> np.ndarray:
    """Repeat the last vertex of `points` (P, 3) so it has `num_points` vertices (NumPy).

    Padding adds zero-length segments at the end, which leave every function here unchanged;
    it lets paths of different tracks be stacked into one (N, num_points, 3) array.
    """
    points = np.asarray(points)
    if num_points < len(points):
        raise ValueError(f"cannot pad a path of {len(points)} points to {num_points}")
    tail = np.repeat(points[-1:], num_points - len(points), axis=0)
    return np.concatenate([points, tail], axis=0)


def path_length(path: PathArrays):
    """Total arclength of the path, m. Shape (...)."""
    return path.cum_len[..., -1]


def _safe_divide(numerator, denominator, xp):
    """numerator / denominator, 0 where the denominator is 0 (keeps jax gradients finite)."""
    nonzero = denominator > 0
    return xp.where(nonzero, numerator / xp.where(nonzero, denominator, 1.0), 0.0)


def closest_point_on_path(path: PathArrays, p, xp=np, arclength_range_m=None, velocity_mps=None,
                          direction_weight_m: float = 0.0):
    """Closest point on the polyline to each query point.

    path: PathArrays whose batch dims broadcast with those of `p`.
    p: (..., 3) query positions, m.
    arclength_range_m: optional (lo, hi), each () or (...): only the path piece between these
    arclengths is searched, so a point between two distant parts of the path that pass close
    to each other keeps to the part it is on (progress tracking); None: the whole path.
    velocity_mps (..., 3) and direction_weight_m (a static float >= 0): where the weight is > 0,
    each segment's point is ranked by its distance plus weight * against, with against =
    max(0, -(direction . v)) / max(|v|, 1 m/s) for the segment's unit direction: the share of
    the velocity that runs against the segment, scaled down below 1 m/s. On a path that doubles
    back on itself (into a doorway and out again, legs 0.1 m apart) the way in and the way out
    are then told apart by the direction of flight, not by which is a few cm nearer. The
    returned distance is the plain distance to the chosen point.
    Returns (point (..., 3) m, arclength_m (...) from the path start, distance_m (...)).
    Ties go to the earliest segment, so progress along a path never skips a revisit.
    """
    p = xp.asarray(p)
    offset = p[..., None, :] - path.seg_start  # (..., S, 3)
    seg_len_sq = xp.sum(path.seg_vec * path.seg_vec, axis=-1)  # (..., S)
    t = xp.clip(_safe_divide(xp.sum(offset * path.seg_vec, axis=-1), seg_len_sq, xp), 0.0, 1.0)
    seg_first = path.cum_len[..., :-1]  # (..., S) arclength of each segment's start
    arclength = seg_first + t * path.seg_len  # (..., S)
    in_window = None
    if arclength_range_m is not None:
        range_lo, range_hi = (xp.asarray(bound)[..., None] for bound in arclength_range_m)
        lo = xp.maximum(seg_first, range_lo)
        hi = xp.minimum(path.cum_len[..., 1:], range_hi)
        in_window = lo <= hi
        arclength = xp.clip(arclength, lo, hi)
        t = _safe_divide(arclength - seg_first, path.seg_len, xp)
    foot = path.seg_start + t[..., None] * path.seg_vec  # (..., S, 3)
    dist = xp.linalg.norm(p[..., None, :] - foot, axis=-1)  # (..., S)
    rank = dist
    if direction_weight_m > 0:
        velocity = xp.asarray(velocity_mps)
        along_velocity = xp.sum(path.seg_vec * velocity[..., None, :], axis=-1)  # (..., S)
        speed = xp.maximum(xp.linalg.norm(velocity, axis=-1), 1.0)[..., None]  # (..., 1)
        against = _safe_divide(xp.maximum(-along_velocity, 0.0), path.seg_len * speed, xp)
        rank = dist + direction_weight_m * against
    search = rank if in_window is None else xp.where(in_window, rank, xp.inf)
    best = xp.argmin(search, axis=-1)[..., None]  # (..., 1)
    point = xp.take_along_axis(foot, best[..., None], axis=-2)[..., 0, :]
    arclength_m = xp.take_along_axis(arclength, best, axis=-1)[..., 0]
    distance_m = xp.take_along_axis(dist, best, axis=-1)[..., 0]
    return point, arclength_m, distance_m


def turn_angles_rad(points) -> np.ndarray:
    """Angle (rad) between the segments before and after each inner vertex of the polyline
    `points` (P, 3), whose segments must all have length > 0 (NumPy). (P - 2,)."""
    chords = np.diff(points, axis=0)  # (P - 1, 3)
    unit = chords / np.linalg.norm(chords, axis=-1)[:, None]
    return np.arccos(np.clip(np.sum(unit[:-1] * unit[1:], axis=-1), -1.0, 1.0))


def path_turn_backs(points, min_turn_deg: float = 135.0):
    """Inner vertices where the polyline `points` (P, 3) turns by at least min_turn_deg (NumPy):
    places where the path doubles back on itself, as into a doorway and out again. There the
    plain closest point cannot tell the way in from the way out (TaskConfig.
    path_direction_weight_m). A repeated vertex counts as its last copy.
    Returns [(vertex index, turn angle in degrees)], in path order."""
    points = np.asarray(points, dtype=float)
    # Keep each vertex whose next segment has length (and the last): no zero-length segments.
    kept = np.flatnonzero(np.append(np.linalg.norm(np.diff(points, axis=0), axis=-1) > 0, True))
    angles_deg = np.degrees(turn_angles_rad(points[kept]))
    return [(int(vertex), float(angle)) for vertex, angle in zip(kept[1:-1], angles_deg)
            if angle >= min_turn_deg]


def point_at_arclength(path: PathArrays, arclength_m, xp=np):
    """Point of the path at arclength_m (...,) m, clipped to [0, length]. Returns (..., 3) m."""
    s = xp.clip(xp.asarray(arclength_m), 0.0, path.cum_len[..., -1])  # (...)
    return _point_at_clipped_arclength(path, s[..., None], xp)[..., 0, :]


def _point_at_clipped_arclength(path: PathArrays, s, xp):
    """Point at arclength samples s (..., K) with s already within [0, length]. (..., K, 3)."""
    num_segments = path.seg_len.shape[-1]
    # Segment index = number of interior vertices at or before s; the inner vertices are
    # compared (not searchsorted) so batched paths work as well.
    inner_cum = path.cum_len[..., 1:-1]  # (..., S-1)
    inner_cum = inner_cum[..., None, :] if path.cum_len.ndim > 1 else inner_cum
    index = xp.sum(s[..., None] >= inner_cum, axis=-1)  # (..., K)
    index = xp.clip(index, 0, num_segments - 1)
    seg_start = _gather_segments(path.seg_start, index, xp)  # (..., K, 3)
    seg_vec = _gather_segments(path.seg_vec, index, xp)  # (..., K, 3)
    seg_len = _gather_segments(path.seg_len[..., None], index, xp)[..., 0]  # (..., K)
    seg_cum = _gather_segments(path.cum_len[..., :-1, None], index, xp)[..., 0]  # (..., K)
    t = xp.clip(_safe_divide(s - seg_cum, seg_len, xp), 0.0, 1.0)
    return seg_start + t[..., None] * seg_vec


def _gather_segments(per_segment, index, xp):
    """Rows of per_segment (..., S, k) at index (..., K) -> (..., K, k)."""
    per_segment = xp.asarray(per_segment)
    missing = index.ndim + 1 - per_segment.ndim  # leading dims the (unbatched) path lacks
    per_segment = per_segment.reshape((1,) * missing + per_segment.shape)
    return xp.take_along_axis(per_segment, index[..., None], axis=-2)


def samples_ahead(path: PathArrays, arclength_m, step_m: float, max_ahead_m: float, xp=np):
    """Path points at arclength_m + k * step_m, k = 0..K-1, K = ceil(max_ahead_m / step_m) + 1.

    arclength_m: (...,) start arclengths, m. Samples past the path end sit on the end vertex.
    Returns (points (..., K, 3) m, sample arclengths (..., K) m). K is static (Python ints).
    """
    num_samples = int(math.ceil(max_ahead_m / step_m)) + 1
    offsets = step_m * xp.arange(num_samples, dtype=path.cum_len.dtype)  # (K,)
    length = path.cum_len[..., -1:]  # (..., 1)
    s = xp.clip(xp.asarray(arclength_m)[..., None] + offsets, 0.0, length)  # (..., K)
    return _point_at_clipped_arclength(path, s, xp), s


def segment_is_free(
    start, end, sdf_fn: Callable, clearance_m, num_samples: int, xp=np
):
    """Whether the straight segment start -> end keeps at least `clearance_m` from obstacles.

    start, end: (..., 3) m, broadcastable. sdf_fn maps points (..., 3) to signed distance (...).
    The segment is sampled at num_samples evenly spaced points excluding `start` itself (the
    viewer's own clearance is not the question), so obstacles thinner than the sample spacing
    minus twice the clearance can slip between samples. Returns bool (...).

    The samples are looked up one position along the segments at a time, each (...) array of
    them and-ed into the result, rather than as one (..., M) array. The result is the same, but
    XLA no longer materializes (..., M) arrays of the SDF's corner lookups (the task's 17 lines x
    17 samples per env, 4 bytes each, several of them). With those, the MJX env ran slower at
    65,536 envs than at 16,384; one sample at a time, it runs 1.45x faster at 65,536 on an H200
    and as fast at 16,384 (README, "Benchmarks"). That the arrays spilled out of the GPU's L2
    cache is the likely reason, not a measured one.
    """
    if num_samples < 1:
        raise ValueError(f"segment_is_free: num_samples = {num_samples!r} must be at least 1")
    start = xp.asarray(start)
    delta = xp.asarray(end) - start
    dtype = start.dtype
    free = None
    for index in range(1, num_samples + 1):
        u = xp.asarray(index, dtype=dtype) / xp.asarray(num_samples, dtype=dtype)
        sample_free = sdf_fn(start + u * delta) >= clearance_m  # (...)
        free = sample_free if free is None else xp.logical_and(free, sample_free)
    return free


def furthest_visible_point(
    path: PathArrays,
    p,
    arclength_m,
    sdf_fn: Callable,
    clearance_m,
    step_m: float,
    max_ahead_m: float,
    xp=np,
    los_step_m: float | None = None,
):
    """Furthest point on the guiding path directly visible from p (thesis §4.1.5).

    Walks forward along the path from arclength_m (normally the closest point's) in steps of
    step_m up to max_ahead_m ahead and stops at the first sample whose line of sight from p
    comes closer than clearance_m to an obstacle; returns the last sample before it. The start
    sample itself is always returned when nothing further is visible.

    path: PathArrays; p: (..., 3) m; arclength_m: (...,) m; sdf_fn: points (..., 3) -> (...) m.
    step_m, max_ahead_m, los_step_m: static Python floats (they fix array shapes); the line of
    sight is sampled every los_step_m (default step_m) over a length of max_ahead_m, i.e. with a
    fixed count of samples per line.
    Returns point (..., 3) m.
    """
    p = xp.asarray(p)
    points, _ = samples_ahead(path, arclength_m, step_m, max_ahead_m, xp)  # (..., K, 3)
    los_samples = int(math.ceil(max_ahead_m / (los_step_m or step_m))) + 1
    visible = segment_is_free(p[..., None, :], points, sdf_fn, clearance_m, los_samples, xp)
    # The start sample always counts: only later samples can stop the walk.
    num_samples = points.shape[-2]
    blocked = xp.logical_and(xp.logical_not(visible), xp.arange(num_samples) > 0)  # (..., K)
    first_blocked = xp.where(xp.any(blocked, axis=-1), xp.argmax(blocked, axis=-1), num_samples)
    last_visible = (first_blocked - 1)[..., None, None]  # (..., 1, 1)
    return xp.take_along_axis(points, last_visible, axis=-2)[..., 0, :]


def waypoint_crossing(p_prev, p_next, wp_pos, wp_dir, wp_tol, xp=np):
    """Whether the step p_prev -> p_next passes the waypoint (thesis eq. 3.20).

    The waypoint is the disc of radius wp_tol (m) around wp_pos in the plane through wp_pos
    normal to wp_dir. The step passes it when it goes from strictly behind the plane to on or
    beyond it (so a step ending on the plane counts once and the next one, starting on it, does
    not) and the crossing point g = (1 - u) p_prev + u p_next lies within wp_tol of wp_pos.
    wp_dir need not be unit length: only its orientation matters.

    p_prev, p_next, wp_pos, wp_dir: (..., 3) m, broadcastable; wp_tol: (...) m.
    Returns (passed bool (...), crossing distance to the centre (...) m, +inf where the step
    does not cross the plane in the passing direction).
    """
    p_prev = xp.asarray(p_prev)
    p_next = xp.asarray(p_next)
    height_prev = xp.sum((p_prev - wp_pos) * wp_dir, axis=-1)  # (...) signed, along wp_dir
    height_next = xp.sum((p_next - wp_pos) * wp_dir, axis=-1)
    crosses = xp.logical_and(height_prev < 0, height_next >= 0)
    u = _safe_divide(-height_prev, height_next - height_prev, xp)  # in [0, 1] where crosses
    crossing_point = p_prev + u[..., None] * (p_next - p_prev)
    distance = xp.linalg.norm(crossing_point - wp_pos, axis=-1)
    distance_m = xp.where(crosses, distance, xp.inf)
    passed = xp.logical_and(crosses, distance_m <= wp_tol)
    return passed, distance_m
