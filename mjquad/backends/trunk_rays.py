"""Depth rays against a track's own trunks and the ground (mjquad.task.obstacles.TrunkSet).

Used by both backends for MjQuad-ForestRandom-v0, whose obstacles change with the track and so
cannot be a static scene of the MuJoCo model. The intersections are MuJoCo's (engine_ray.c
semantics, as in mjquad.backends.mjx_rays): each trunk is a capsule whose axis runs from z = 0 to
the trunk height, the ground an unbounded plane z = 0 hit from above. The capsule test is
written for vertical axes that start on the ground (no rotation, no bottom cap), component by
component with ray_geometry's sphere_roots. A ray whose nearest hit lies beyond
max_range_m, or that hits nothing, reads -1, as on the static casters.

Culling (JAX): with num_candidates < M only the num_candidates trunks nearest to the ray origin
are intersected (jax.lax.top_k on the horizontal distance to their surfaces). The result is
exact while no more than that many trunks lie within ray range; `culled_in_range` counts the
ones dropped. NumPy keeps, for every env, as many nearest trunks as the most any env of the
batch has within range: exact, with nothing culled.
"""

from __future__ import annotations

import numpy as np

from mjquad.backends.ray_geometry import (
    BOUND_MARGIN_M,
    first_nonnegative,
    ray_plane,
    sphere_roots,
)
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
    gap = xp.linalg.norm(origin_m[:, None, :2] - xy, axis=-1) - radius - BOUND_MARGIN_M  # (N, M)
    in_range = xp.sum(gap <= max_range_m, axis=-1)
    culled = xp.zeros_like(in_range)
    if xp is np:
        # Exact culling: the trunks out of range cannot give a hit within it, so each env keeps
        # its nearest max(in_range) trunks (a batch-wide count keeps the arrays rectangular).
        keep = max(int(in_range.max(initial=0)), 1)
        if keep < radius.shape[-1]:
            nearest = np.argpartition(gap, keep - 1, axis=-1)[:, :keep]  # (N, keep)
            xy = np.take_along_axis(xy, nearest[..., None], axis=1)
            radius = np.take_along_axis(radius, nearest, axis=1)
    elif num_candidates is not None and num_candidates < radius.shape[-1]:
        import jax

        _, nearest = jax.lax.top_k(-gap, num_candidates)  # (N, K)
        xy = xp.take_along_axis(xy, nearest[..., None], axis=1)
        radius = xp.take_along_axis(radius, nearest, axis=1)
        culled = xp.maximum(in_range - num_candidates, 0)
    offset = origin_m[:, None, :2] - xy  # (N, K, 2) ray origin relative to each trunk axis
    hit = _trunk_hits(offset[:, None, :, 0], offset[:, None, :, 1], origin_m[:, None, None, 2],
                      directions[:, :, None, 0], directions[:, :, None, 1],
                      directions[:, :, None, 2], radius[:, None, :],
                      xp.asarray(trunks.height_m, dtype), xp)  # (N, R, K)
    ground = ray_plane(origin_m[:, None, :], directions, xp.zeros((1, 1, 2), dtype), xp)
    best = xp.minimum(xp.min(hit, axis=-1), ground)  # (N, R)
    return xp.where(best <= max_range_m, best, -1.0), in_range, culled


def _trunk_hits(qx, qy, oz, vx, vy, vz, radius, height_m, xp):
    """First hit (inf: none) of rays with vertical capsules whose axis runs from z = 0 to
    height_m, component by component (arrays broadcast to (N, R, K)): MuJoCo's ray_capsule
    (the side between the axis ends, then the outer half of the top cap sphere). The bottom cap
    lies below the ground, which every ray from above the ground hits first, so it is left out.
    q: ray origin minus the trunk's axis point (x, y); oz: origin height; v: ray direction."""
    side0, side1 = sphere_roots([qx, qy], [vx, vy], radius, xp)
    side = first_nonnegative(side0, side1, xp)
    side_z = oz + side * vz
    best = xp.where((side_z >= 0.0) & (side_z <= height_m), side, xp.inf)
    for root in sphere_roots([qx, qy, oz - height_m], [vx, vy, vz], radius, xp):  # the top cap
        outer = oz + root * vz >= height_m
        best = xp.where((root >= 0) & outer & (root < best), root, best)
    return best
