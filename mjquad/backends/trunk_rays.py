"""Depth rays against a track's own trunks and the ground (mjquad.task.obstacles.TrunkSet).

Used by both backends for MjQuad-ForestRandom-v0, whose obstacles change with the track and so
cannot be a static scene of the MuJoCo model. The intersections are MuJoCo's (the functions of
mjquad.backends.mjx_rays, engine_ray.c semantics): each trunk is a capsule whose axis runs from
z = 0 to the trunk height, the ground an unbounded plane z = 0 hit from above. A ray whose
nearest hit lies beyond max_range_m, or that hits nothing, reads -1, as on the static casters.

Culling (JAX): with num_candidates < M only the num_candidates trunks nearest to the ray origin
are intersected (jax.lax.top_k on the horizontal distance to their surfaces). The result is
exact while no more than that many trunks lie within ray range; `culled_in_range` counts the
ones dropped. NumPy intersects every trunk.
"""

from __future__ import annotations

import numpy as np

from mjquad.backends.mjx_rays import BOUND_MARGIN_M, ray_capsule, ray_plane
from mjquad.task.obstacles import TrunkSet


def cast_trunk_rays(trunks: TrunkSet, track_id, origin_m, directions, max_range_m: float,
                    xp=np, num_candidates: int | None = None):
    """Distances (N, R) (m, -1: nothing within max_range_m) of rays from origin_m (N, 3) along
    unit world directions (N, R, 3), against the trunks of track track_id (N,) and the ground.
    Returns (distances, in_range (N,) int, culled_in_range (N,) int)."""
    origin_m = xp.asarray(origin_m)
    dtype = origin_m.dtype
    xy = xp.asarray(trunks.xy_m[track_id], dtype)  # (N, M, 2)
    radius = xp.asarray(trunks.radius_m[track_id], dtype)  # (N, M)
    half_height = xp.asarray(trunks.height_m, dtype) / 2
    gap = xp.linalg.norm(origin_m[:, None, :2] - xy, axis=-1) - radius - BOUND_MARGIN_M  # (N, M)
    in_range = xp.sum(gap <= max_range_m, axis=-1)
    culled = xp.zeros_like(in_range)
    if xp is not np and num_candidates is not None and num_candidates < radius.shape[-1]:
        import jax

        _, nearest = jax.lax.top_k(-gap, num_candidates)  # (N, K)
        xy = xp.take_along_axis(xy, nearest[..., None], axis=1)
        radius = xp.take_along_axis(radius, nearest, axis=1)
        culled = xp.maximum(in_range - num_candidates, 0)
    # Each capsule's frame: centred at half height, axis along world z (no rotation).
    centre_z = xp.broadcast_to(half_height, radius.shape)
    centre = xp.concatenate([xy, centre_z[..., None]], axis=-1)  # (N, K, 3)
    point = origin_m[:, None, None, :] - centre[:, None, :, :]  # (N, 1, K, 3)
    size = xp.stack([radius, xp.broadcast_to(half_height, radius.shape)], axis=-1)  # (N, K, 2)
    vec = directions[:, :, None, :]  # (N, R, 1, 3)
    hit = ray_capsule(point, vec, size[:, None, :, :], xp)  # (N, R, K)
    ground = ray_plane(origin_m[:, None, :], directions, xp.zeros((1, 1, 2), dtype), xp)
    best = xp.minimum(xp.min(hit, axis=-1), ground)  # (N, R)
    return xp.where(best <= max_range_m, best, -1.0), in_range, culled
