"""Per-track obstacles of any pose: capsules with an arbitrary axis, boxes turned about world z,
the ground z = 0 and an optional ceiling plane per track.

The mixed procedural worlds (MjQuad-MixedRandom, mjquad.scene.random_mixed) give every track its
own obstacles, like the forests' TrunkSet (mjquad.task.obstacles), but their trunks lean, their
boxes (walls with openings, gates, blocks) are turned by the variant's yaw and some have a roof.
This module gives the exact signed distance to the union of a track's obstacles, the ground
half-space z < 0 and the ceiling half-space z > ceiling_m, per environment. It is generic over
the array module (numpy or jax.numpy) and jittable; the depth rays against the same set are
mjquad.backends.obstacle_rays.

Padding: tracks with fewer capsules or boxes than the set's widest are padded with zero-size
ones far outside any flight volume (PADDING_XY_M); a track without a ceiling has one at
NO_CEILING_M, far above any ray's reach.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

from mjquad.task.obstacles import PADDING_XY_M

# Ceiling height (m) of a track without a ceiling: far beyond any flight volume and ray range.
NO_CEILING_M = 1.0e4


class ObstacleSet(NamedTuple):
    """T tracks' obstacles, padded to C capsules and B boxes (world frame, m)."""

    capsule_start_m: object  # (T, C, 3) one end of each capsule's axis
    capsule_end_m: object  # (T, C, 3) the other end
    capsule_radius_m: object  # (T, C)
    box_centre_m: object  # (T, B, 3)
    box_half_m: object  # (T, B, 3) half sizes along the box's own axes
    box_cos_sin: object  # (T, B, 2) cos, sin of the box's yaw: its x axis is (cos, sin, 0)
    ceiling_m: object  # (T,) height of the ceiling plane (NO_CEILING_M: none)

    @property
    def max_capsules(self) -> int:
        return int(self.capsule_radius_m.shape[-1])

    @property
    def max_boxes(self) -> int:
        return int(self.box_half_m.shape[-2])


class TrackObstacles(NamedTuple):
    """One track's obstacles before padding (NumPy, world frame)."""

    capsule_start_m: np.ndarray  # (c, 3)
    capsule_end_m: np.ndarray  # (c, 3)
    capsule_radius_m: np.ndarray  # (c,)
    box_centre_m: np.ndarray  # (b, 3)
    box_half_m: np.ndarray  # (b, 3)
    box_yaw_rad: np.ndarray  # (b,)
    ceiling_m: float | None  # None: no ceiling


def obstacle_set(tracks: Sequence[TrackObstacles], max_capsules: int | None = None,
                 max_boxes: int | None = None) -> ObstacleSet:
    """Stack per-track obstacles into a padded ObstacleSet (NumPy). At least one (padding)
    capsule and box per track, so the arrays are never empty."""
    capsules = [len(t.capsule_radius_m) for t in tracks]
    boxes = [len(t.box_yaw_rad) for t in tracks]
    width_c = max(capsules + [1]) if max_capsules is None else int(max_capsules)
    width_b = max(boxes + [1]) if max_boxes is None else int(max_boxes)
    if max(capsules + [0]) > width_c or max(boxes + [0]) > width_b:
        raise ValueError(f"a track has {max(capsules)} capsules and {max(boxes)} boxes, more "
                         f"than max_capsules={width_c} / max_boxes={width_b}")
    count = len(tracks)
    far = np.array([PADDING_XY_M, PADDING_XY_M, 0.0])
    start = np.broadcast_to(far, (count, width_c, 3)).copy()
    end = start + np.array([0.0, 0.0, 1.0])
    radius = np.zeros((count, width_c))
    centre = np.broadcast_to(far, (count, width_b, 3)).copy()
    half = np.zeros((count, width_b, 3))
    cos_sin = np.broadcast_to(np.array([1.0, 0.0]), (count, width_b, 2)).copy()
    ceiling = np.full(count, NO_CEILING_M)
    for i, track in enumerate(tracks):
        c, b = len(track.capsule_radius_m), len(track.box_yaw_rad)
        start[i, :c] = np.asarray(track.capsule_start_m, float).reshape(-1, 3)
        end[i, :c] = np.asarray(track.capsule_end_m, float).reshape(-1, 3)
        radius[i, :c] = track.capsule_radius_m
        centre[i, :b] = np.asarray(track.box_centre_m, float).reshape(-1, 3)
        half[i, :b] = np.asarray(track.box_half_m, float).reshape(-1, 3)
        yaw = np.asarray(track.box_yaw_rad, float)
        cos_sin[i, :b] = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
        if track.ceiling_m is not None:
            ceiling[i] = float(track.ceiling_m)
    return ObstacleSet(start, end, radius, centre, half, cos_sin, ceiling)


def obstacle_set_as(obstacles: ObstacleSet, xp) -> ObstacleSet:
    return ObstacleSet(*(xp.asarray(value) for value in obstacles))


def c_arrays(obstacles: ObstacleSet) -> ObstacleSet:
    """The set's arrays as C-ordered float64 NumPy arrays (no copy for obstacle_set's), for the
    compiled rays and SDF; raises ValueError when their shapes do not fit together."""
    arrays = ObstacleSet(*(np.ascontiguousarray(a, dtype=np.float64) for a in obstacles))
    tracks, caps, boxes = (arrays.capsule_radius_m.shape[0], arrays.capsule_radius_m.shape[-1],
                           arrays.box_half_m.shape[-2])
    if (arrays.capsule_radius_m.ndim != 2 or arrays.capsule_start_m.shape != (tracks, caps, 3)
            or arrays.capsule_end_m.shape != (tracks, caps, 3)
            or arrays.box_centre_m.shape != (tracks, boxes, 3)
            or arrays.box_half_m.shape != (tracks, boxes, 3)
            or arrays.box_cos_sin.shape != (tracks, boxes, 2)
            or arrays.ceiling_m.shape != (tracks,)):
        raise ValueError(f"an ObstacleSet of inconsistent shapes: {[a.shape for a in arrays]}")
    return arrays


def capsule_distances(points, start, end, radius, xp=np):
    """Signed distance (..., C) of points (..., 3) to capsules whose axes run from start to end
    ((..., C, 3), broadcast against points[..., None, :]) with radius (..., C). Component by
    component: no (..., C, 3) temporaries beyond the inputs."""
    ax, ay, az = (end[..., k] - start[..., k] for k in range(3))
    dx, dy, dz = (points[..., None, k] - start[..., k] for k in range(3))
    length_sq = ax * ax + ay * ay + az * az
    along = xp.clip((dx * ax + dy * ay + dz * az) / xp.where(length_sq > 0, length_sq, 1.0),
                    0.0, 1.0)  # the closest axis point, as a fraction of the axis
    ox, oy, oz = dx - along * ax, dy - along * ay, dz - along * az
    return xp.sqrt(ox * ox + oy * oy + oz * oz) - radius


def box_distances(points, centre, half, cos_sin, xp=np):
    """Signed distance (..., B) of points (..., 3) to boxes (centre, half sizes (..., B, 3), yaw
    cos/sin (..., B, 2)), exact inside and out."""
    dx, dy, dz = (points[..., None, k] - centre[..., k] for k in range(3))
    cos, sin = cos_sin[..., 0], cos_sin[..., 1]
    qx = xp.abs(cos * dx + sin * dy) - half[..., 0]  # in the box frame, minus the half size
    qy = xp.abs(-sin * dx + cos * dy) - half[..., 1]
    qz = xp.abs(dz) - half[..., 2]
    mx, my, mz = xp.maximum(qx, 0.0), xp.maximum(qy, 0.0), xp.maximum(qz, 0.0)
    inside = xp.minimum(xp.maximum(xp.maximum(qx, qy), qz), 0.0)
    return xp.sqrt(mx * mx + my * my + mz * mz) + inside


def obstacles_sdf(obstacles: ObstacleSet, track_id, points, xp=np):
    """Signed distance (m) of points (N, ..., 3) to environment n's track: the union of its
    capsules, boxes, the ground half-space z < 0 and the ceiling half-space z > ceiling_m of
    track track_id[n] (track_id (N,) int). Returns (N, ...)."""
    points = xp.asarray(points)
    lead = points.shape[:-1]
    flat = points.reshape(lead[0], -1, 3)  # (N, P, 3)

    def rows(values):  # (N, 1, K, ...) the track's obstacles, broadcast over the points
        return values[track_id][:, None]

    capsules = capsule_distances(flat, rows(obstacles.capsule_start_m),
                                 rows(obstacles.capsule_end_m), rows(obstacles.capsule_radius_m),
                                 xp)  # (N, P, C)
    boxes = box_distances(flat, rows(obstacles.box_centre_m), rows(obstacles.box_half_m),
                          rows(obstacles.box_cos_sin), xp)  # (N, P, B)
    z = flat[..., 2]
    planes = xp.minimum(z, obstacles.ceiling_m[track_id][:, None] - z)  # (N, P)
    nearest = xp.minimum(xp.min(capsules, axis=-1), xp.min(boxes, axis=-1))
    return xp.minimum(nearest, planes).reshape(lead)


def track_obstacles_sdf(track: TrackObstacles, points, xp=np):
    """obstacles_sdf of one unpadded track at points (..., 3) (NumPy; for drawing and tests)."""
    points = np.asarray(points, dtype=np.float64)
    stacked = obstacle_set([track])
    return obstacles_sdf(stacked, np.zeros(1, dtype=np.int64), points.reshape(1, -1, 3),
                         xp)[0].reshape(points.shape[:-1])
