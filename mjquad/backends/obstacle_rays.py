"""Depth rays against a track's own obstacles of any pose (mjquad.task.mixed_obstacles).

Used by both backends for MjQuad-MixedRandom, whose obstacles change with the track: capsules
with an arbitrary axis, boxes turned about world z, the ground z = 0 (hit from above) and a
ceiling plane z = ceiling_m (hit from below). The intersections follow MuJoCo's (engine_ray.c,
as mjquad.backends.mjx_rays and trunk_rays do): a capsule is its cylinder between the flat ends
plus the outer half of each end sphere, a box is hit by the slab method (from inside: where the
ray leaves it), a plane only from its front side. Everything is written component by component
(no (..., 3) temporaries), in the capsule's axis or the box's yaw frame. A ray whose nearest hit
lies beyond max_range_m, or that hits nothing, reads -1.

Culling, per obstacle kind (capsules, boxes) as trunk_rays does: the exact distance from the ray
origin to each obstacle (mixed_obstacles) bounds its hits. NumPy keeps, for every env, as many
nearest ones as the most any env of the batch has within range (exact). JAX keeps the
num_candidates nearest (jax.lax.top_k): exact while no more lie within range, and
`culled_in_range` counts the ones dropped.
"""

from __future__ import annotations

import numpy as np

from mjquad.backends.ray_geometry import (
    BOUND_MARGIN_M,
    MIN_VALUE,
    first_nonnegative,
    ray_plane,
    slab_hit,
    sphere_roots,
)
from mjquad.task.mixed_obstacles import ObstacleSet, box_distances, capsule_distances

# Capsules and boxes of the current track the JAX rays test per step. The most within the 10 m
# ray range at 2,000 points in each of 32 variants' flight volumes is measured in
# tests/test_mixed_random.py (culling drops none there).
CAPSULE_CANDIDATES = 32
BOX_CANDIDATES = 24


def _keep_nearest(gap, values, max_range_m, xp, num_candidates):
    """The nearest obstacles of each env: (in_range (N,), culled (N,), kept values). gap (N, K):
    distance from the origin minus the margin; values: arrays (N, K, ...) to gather."""
    in_range = xp.sum(gap <= max_range_m, axis=-1)
    culled = xp.zeros_like(in_range)
    count = gap.shape[-1]
    if xp is np:
        keep = max(int(in_range.max(initial=0)), 1)
        if keep >= count:
            return in_range, culled, values
        nearest = np.argpartition(gap, keep - 1, axis=-1)[:, :keep]  # (N, keep)
    elif num_candidates is not None and num_candidates < count:
        import jax

        _, nearest = jax.lax.top_k(-gap, num_candidates)  # (N, K)
        culled = xp.maximum(in_range - num_candidates, 0)
    else:
        return in_range, culled, values
    kept = [xp.take_along_axis(v, nearest.reshape(nearest.shape + (1,) * (v.ndim - 2)), axis=1)
            for v in values]
    return in_range, culled, kept


def cast_obstacle_rays(obstacles: ObstacleSet, track_id, origin_m, directions,
                       max_range_m: float, xp=np, num_candidates=(None, None)):
    """Distances (N, R) (m, -1: nothing within max_range_m) of rays from origin_m (N, 3) along
    unit world directions (N, R, 3), against the obstacles of track track_id (N,), the ground
    and the track's ceiling. num_candidates: (capsules, boxes) kept per env on JAX (None: all).
    Returns (distances, in_range (N,) int, culled_in_range (N,) int)."""
    origin_m = xp.asarray(origin_m)
    dtype = origin_m.dtype
    directions = xp.asarray(directions, dtype)

    def rows(values):
        return xp.asarray(values[track_id], dtype)

    start, end, radius = (rows(obstacles.capsule_start_m), rows(obstacles.capsule_end_m),
                          rows(obstacles.capsule_radius_m))  # (N, C, 3), (N, C, 3), (N, C)
    centre, half, cos_sin = (rows(obstacles.box_centre_m), rows(obstacles.box_half_m),
                             rows(obstacles.box_cos_sin))  # (N, B, 3), (N, B, 3), (N, B, 2)
    capsule_gap = capsule_distances(origin_m, start, end, radius, xp) - BOUND_MARGIN_M  # (N, C)
    box_gap = box_distances(origin_m, centre, half, cos_sin, xp) - BOUND_MARGIN_M  # (N, B)
    capsules_in, capsules_culled, (start, end, radius) = _keep_nearest(
        capsule_gap, [start, end, radius], max_range_m, xp, num_candidates[0])
    boxes_in, boxes_culled, (centre, half, cos_sin) = _keep_nearest(
        box_gap, [centre, half, cos_sin], max_range_m, xp, num_candidates[1])

    o = [origin_m[:, None, None, k] for k in range(3)]  # each (N, 1, 1)
    v = [directions[:, :, None, k] for k in range(3)]  # each (N, R, 1)
    capsule_hit = _capsule_hits(o, v, start[:, None], end[:, None], radius[:, None], xp)
    box_hit = _box_hits(o, v, centre[:, None], half[:, None], cos_sin[:, None], xp)
    ground = ray_plane(origin_m[:, None, :], directions, xp.zeros((1, 1, 2), dtype), xp)  # (N, R)
    rising = directions[..., 2] >= MIN_VALUE
    to_ceiling = ((rows(obstacles.ceiling_m)[:, None] - origin_m[:, None, 2])
                  / xp.where(rising, directions[..., 2], 1.0))
    ceiling = xp.where(rising & (to_ceiling >= 0), to_ceiling, xp.inf)  # (N, R)
    best = xp.minimum(xp.minimum(xp.min(capsule_hit, axis=-1), xp.min(box_hit, axis=-1)),
                      xp.minimum(ground, ceiling))
    return (xp.where(best <= max_range_m, best, -1.0), capsules_in + boxes_in,
            capsules_culled + boxes_culled)


def _capsule_hits(o, v, start, end, radius, xp):
    """First hit (inf: none) of rays (origin o, direction v: lists of 3 components) with
    capsules (start, end (..., K, 3), radius (..., K)); arrays broadcast to (N, R, K). In the
    capsule's frame: the side is the circle of the components across the axis, valid between
    the flat ends; then the outer half of each end sphere (MuJoCo's ray_capsule)."""
    axis = [end[..., k] - start[..., k] for k in range(3)]
    length = xp.sqrt(sum(a * a for a in axis))
    safe = xp.where(length > 0, length, 1.0)
    unit = [a / safe for a in axis]
    offset = [o[k] - start[..., k] for k in range(3)]  # ray origin from the axis start
    along_o = sum(d * u for d, u in zip(offset, unit))  # axial coordinate of the origin
    along_v = sum(d * u for d, u in zip(v, unit))
    across_o = [d - along_o * u for d, u in zip(offset, unit)]
    across_v = [d - along_v * u for d, u in zip(v, unit)]
    side0, side1 = sphere_roots(across_o, across_v, radius, xp)
    side = first_nonnegative(side0, side1, xp)
    side_along = along_o + side * along_v
    best = xp.where((side_along >= 0.0) & (side_along <= length), side, xp.inf)
    for at_end in (False, True):
        cap = [d - u * length for d, u in zip(offset, unit)] if at_end else offset
        for root in sphere_roots(cap, v, radius, xp):
            along = along_o + root * along_v
            outer = along >= length if at_end else along <= 0.0
            best = xp.where((root >= 0) & outer & (root < best), root, best)
    return best


def _box_hits(o, v, centre, half, cos_sin, xp):
    """First hit (inf: none) of rays with boxes (centre, half sizes (..., K, 3), yaw cos/sin
    (..., K, 2)), by the slab method in the box frame (mjx_rays.ray_box, component by
    component): an axis whose direction is within MIN_VALUE of 0 has no faces to hit."""
    cos, sin = cos_sin[..., 0], cos_sin[..., 1]
    dx, dy, dz = (o[k] - centre[..., k] for k in range(3))
    point = [cos * dx + sin * dy, -sin * dx + cos * dy, dz]
    vec = [cos * v[0] + sin * v[1], -sin * v[0] + cos * v[1], v[2]]
    return slab_hit(point, vec, [half[..., k] for k in range(3)], xp)
