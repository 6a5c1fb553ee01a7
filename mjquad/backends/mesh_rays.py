"""Depth rays against a scene's static mesh triangles in JAX, culled per environment.

mjx.ray tests every ray against every geom, and a mesh geom against all of its triangles. This
caster takes the world-frame triangles of the scene's hittable mesh geoms once
(`build_mesh_ray_scene`), buckets them by a uniform grid into clusters of 32 with bounding
spheres (mjquad.scene.triangle_grid), and per environment and step:
  1. keeps the clusters whose sphere lies within the ray range of the origin and inside the
     cone that bounds all the rays (axis: their mean direction; half angle: the widest ray),
     the `num_candidates` (64) nearest of them (jax.lax.top_k on the distance to the sphere);
  2. per ray, of those, the `ray_candidates` (8) whose bounding box the ray enters first
     within the range, and
  3. intersects each ray with the triangles of its clusters (Moller-Trumbore), taking the
     nearest hit: 144 x 8 x 32 ray-triangle tests per step.
A cluster outside the range or the cone cannot hold a hit within the range, and one whose box
a ray enters after its nearest hit cannot hold a nearer one, so the result is exact unless
stage 1 drops a candidate or a ray passes through more than 8 boxes before its hit;
`RayCastResult.culled_in_range` counts both (0: exact).

Semantics follow mj_ray on mesh geoms: triangles are two-sided, a hit counts at t >= 0 with
barycentric coordinates in [0, 1] (edges included), a ray parallel to a triangle misses it; the
nearest hit wins and one beyond max_range_m, or none, reads -1.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjquad.backends.mjx_rays import BOUND_MARGIN_M, RayCastResult
from mjquad.backends.static_rays import RayModelError, hittable_geoms
from mjquad.scene.triangle_grid import (DEFAULT_CELL_M, DEFAULT_CLUSTER_SIZE, TriangleClusters,
                                        cluster_triangles)

MESH = int(mujoco.mjtGeom.mjGEOM_MESH)
# Clusters (of up to DEFAULT_CLUSTER_SIZE triangles) kept per ray origin, in range and in view
# of the rays: the most seen on the 12k-triangle OBJ forest of bench/bench_mesh_depth.py was 57
# at 400 random poses of its flight volume.
DEFAULT_CANDIDATES = 64
# Of those, the clusters each ray tests the triangles of: the first its path enters. On that
# forest (400 random level poses) 4 left 0.4 % of the rays more than 1 cm off (all flagged by
# the counter); 8 matched mj_ray everywhere.
DEFAULT_RAY_CANDIDATES = 8
# Added to the cone's half angle (rad), far above the float32 error of arccos near 0 (~5e-4).
ANGLE_MARGIN_RAD = 2e-3


@dataclass(frozen=True)
class MeshRayScene:
    """The triangle clusters of the scene's mesh geoms and the ray range (m)."""

    clusters: TriangleClusters
    num_candidates: int  # clusters kept per ray origin (stage 1), <= number of clusters
    ray_candidates: int  # of those, clusters whose triangles each ray tests (stage 2)
    max_range_m: float
    geom_ids: np.ndarray  # (M,) the mesh geoms the triangles come from

    @property
    def culled(self) -> bool:
        return self.num_candidates < self.clusters.num_clusters


def mesh_geoms(model: mujoco.MjModel, exclude_body: int) -> np.ndarray:
    """Ids of the hittable mesh geoms (see static_rays.hittable_geoms)."""
    ids = hittable_geoms(model, exclude_body)
    return ids[model.geom_type[ids] == MESH]


def mesh_triangles(model: mujoco.MjModel, data: mujoco.MjData, geom_ids) -> np.ndarray:
    """World-frame triangles (T, 3, 3) (m, float64) of mesh geoms at their poses in `data`."""
    parts = []
    for geom in np.asarray(geom_ids):
        mesh = model.geom_dataid[geom]
        first_vertex, first_face = model.mesh_vertadr[mesh], model.mesh_faceadr[mesh]
        vertices = model.mesh_vert[first_vertex:first_vertex + model.mesh_vertnum[mesh]]
        faces = model.mesh_face[first_face:first_face + model.mesh_facenum[mesh]]
        rotation = data.geom_xmat[geom].reshape(3, 3)
        world = vertices.astype(np.float64) @ rotation.T + data.geom_xpos[geom]  # (V, 3)
        parts.append(world[faces])  # (F, 3, 3)
    return np.concatenate(parts) if parts else np.zeros((0, 3, 3))


def build_mesh_ray_scene(model: mujoco.MjModel, data: mujoco.MjData, exclude_body: int,
                         max_range_m: float, num_candidates: int | None = DEFAULT_CANDIDATES,
                         ray_candidates: int | None = DEFAULT_RAY_CANDIDATES,
                         cell_m: float = DEFAULT_CELL_M,
                         cluster_size: int = DEFAULT_CLUSTER_SIZE) -> MeshRayScene:
    """The hittable mesh geoms of `model` at their poses in `data` (after mj_forward).

    exclude_body: the body whose geoms the rays ignore (the drone), -1 for none; num_candidates:
    clusters kept per ray origin (None: all); ray_candidates: of those, clusters each ray tests
    (None: all); cell_m, cluster_size: the grid (see
    mjquad.scene.triangle_grid). Raises RayModelError without mesh geoms or for a mesh geom
    that is not welded to the world."""
    if not (np.isfinite(max_range_m) and max_range_m > 0):
        raise RayModelError(f"max_range_m must be a positive number, got {max_range_m!r}")
    for name, value in (("num_candidates", num_candidates), ("ray_candidates", ray_candidates)):
        if value is not None and int(value) < 1:
            raise RayModelError(f"{name} must be >= 1 or None, got {value!r}")
    ids = mesh_geoms(model, exclude_body)
    if ids.size == 0:
        raise RayModelError("model has no hittable mesh geoms")
    moving = ids[model.body_weldid[model.geom_bodyid[ids]] != 0]
    if moving.size:
        names = [model.geom(int(i)).name or f"#{int(i)}" for i in moving[:5]]
        raise RayModelError(f"mesh geoms {names} are visible to the rays but not welded to the "
                            "world; the mesh ray caster needs meshes that never move")
    clusters = cluster_triangles(mesh_triangles(model, data, ids), cell_m, cluster_size)
    keep = clusters.num_clusters if num_candidates is None else min(int(num_candidates),
                                                                     clusters.num_clusters)
    per_ray = keep if ray_candidates is None else min(int(ray_candidates), keep)
    return MeshRayScene(clusters, keep, per_ray, float(max_range_m), ids)


def _dot(a, b):
    # einsum, not jnp.sum(a * b, -1): jitted under vmap on the CPU (jax 0.10) that reduction,
    # fused with a broadcast after it, gave wrong values.
    return jnp.einsum("...j,...j->...", a, b)


def ray_triangles(origin, vec, vertices):
    """Ray parameters (..., M) of the hits (inf: none) of rays from origin (..., 3) along vec
    (..., 3) with triangles (..., M, 3, 3) (corner, xyz), Moller-Trumbore, two-sided."""
    v0, v1, v2 = vertices[..., 0, :], vertices[..., 1, :], vertices[..., 2, :]  # (..., M, 3)
    e1, e2 = v1 - v0, v2 - v0
    vec = jnp.broadcast_to(vec[..., None, :], e1.shape)
    p = jnp.cross(vec, e2)
    det = _dot(e1, p)
    parallel = det == 0
    inverse = 1.0 / jnp.where(parallel, 1.0, det)
    s = origin[..., None, :] - v0
    q = jnp.cross(s, e1)
    u, v, t = _dot(s, p) * inverse, _dot(vec, q) * inverse, _dot(e2, q) * inverse
    hit = ~parallel & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0)
    return jnp.where(hit, t, jnp.inf)


def _cone(directions):
    """Axis (..., 3) and half angle (...,) rad of a cone holding every direction (..., R, 3)."""
    unit = directions / jnp.linalg.norm(directions, axis=-1, keepdims=True)
    mean = jnp.sum(unit, axis=-2)
    length = jnp.linalg.norm(mean, axis=-1, keepdims=True)
    axis = jnp.where(length > 1e-6, mean / jnp.maximum(length, 1e-6), unit[..., 0, :])
    cosine = jnp.min(_dot(unit, axis[..., None, :]), axis=-1)
    return axis, jnp.arccos(jnp.clip(cosine, -1.0, 1.0))


def _clusters_in_view(scene: MeshRayScene, origin_m, directions):
    """Stage 1: indices (..., K) of the kept clusters, whether each is a candidate (..., K),
    the candidates in range and view (...,) and those dropped (...,)."""
    clusters = scene.clusters
    dtype = origin_m.dtype
    reach_m = scene.max_range_m * jnp.max(jnp.linalg.norm(directions, axis=-1), axis=-1)
    offset = jnp.asarray(clusters.center_m, dtype) - origin_m[..., None, :]  # (..., C, 3)
    radius = jnp.asarray(clusters.radius_m, dtype)  # (C,)
    distance = jnp.linalg.norm(offset, axis=-1)  # (..., C)
    lower = jnp.maximum(distance - radius, 0.0) - BOUND_MARGIN_M
    axis, half_angle = _cone(directions)
    inside = distance <= radius
    safe = jnp.where(inside, 1.0, distance)
    angle = jnp.arccos(jnp.clip(_dot(offset, axis[..., None, :]) / safe, -1.0, 1.0))
    spread = jnp.arcsin(jnp.clip(radius / safe, 0.0, 1.0))
    in_view = inside | (angle <= half_angle[..., None] + spread + ANGLE_MARGIN_RAD)
    candidate = (lower <= reach_m[..., None]) & in_view  # (..., C)
    in_range = jnp.sum(candidate, axis=-1).astype(jnp.int32)
    if not scene.culled:
        kept = jnp.broadcast_to(jnp.arange(clusters.num_clusters), candidate.shape)
        return kept, candidate, in_range, jnp.zeros_like(in_range)
    _, kept = jax.lax.top_k(jnp.where(candidate, -lower, -jnp.inf), scene.num_candidates)
    dropped = jnp.maximum(in_range - scene.num_candidates, 0)
    return kept, jnp.take_along_axis(candidate, kept, axis=-1), in_range, dropped


def _box_entries(scene: MeshRayScene, origin_m, directions, kept, candidate):
    """Stage 2: ray parameter (..., R, K) where each ray enters each kept cluster's bounding box
    (slab method; 0 from inside; inf: it misses the box within the range)."""
    dtype = origin_m.dtype
    center = jnp.take(jnp.asarray(scene.clusters.center_m, dtype), kept, axis=0)  # (..., K, 3)
    half = jnp.take(jnp.asarray(scene.clusters.half_m, dtype), kept, axis=0) + BOUND_MARGIN_M
    point = (origin_m[..., None, :] - center)[..., None, :, :]  # (..., 1, K, 3) box frame
    vec = directions[..., :, None, :]  # (..., R, 1, 3)
    half = half[..., None, :, :]
    parallel = jnp.abs(vec) <= 1e-12
    inverse = 1.0 / jnp.where(parallel, 1.0, vec)
    t_low, t_high = (-half - point) * inverse, (half - point) * inverse  # (..., R, K, 3)
    between = jnp.abs(point) <= half
    enter = jnp.where(parallel, jnp.where(between, -jnp.inf, jnp.inf),
                      jnp.minimum(t_low, t_high)).max(axis=-1)
    leave = jnp.where(parallel, jnp.where(between, jnp.inf, -jnp.inf),
                      jnp.maximum(t_low, t_high)).min(axis=-1)
    through = (enter <= leave) & (leave >= 0) & (enter <= scene.max_range_m)
    through = through & candidate[..., None, :]
    return jnp.where(through, jnp.maximum(enter, 0.0), jnp.inf)


def cast_mesh_rays(scene: MeshRayScene, origin_m, directions) -> RayCastResult:
    """Cast rays from origin_m (..., 3) along world directions (..., R, 3) (unit for distances
    in m) at the scene's triangles; jittable and vmappable, in the origin's float dtype.

    in_range counts the clusters (of up to 32 triangles) in range and view; culled_in_range
    the ones of those stage 1 dropped plus the rays whose result stage 2 may have changed (a
    dropped cluster's box entered before the ray's nearest hit): 0, the result is exact."""
    origin_m = jnp.asarray(origin_m)
    if not jnp.issubdtype(origin_m.dtype, jnp.floating):
        origin_m = origin_m.astype(jnp.float32)
    dtype = origin_m.dtype
    directions = jnp.asarray(directions, dtype)
    kept, candidate, in_range, dropped = _clusters_in_view(scene, origin_m, directions)
    entries = _box_entries(scene, origin_m, directions, kept, candidate)  # (..., R, K)
    per_ray = min(scene.ray_candidates, kept.shape[-1])
    if per_ray < kept.shape[-1]:
        values, chosen = jax.lax.top_k(-entries, per_ray + 1)  # (..., R, J + 1)
        next_entry, chosen = -values[..., per_ray], chosen[..., :per_ray]
        first_entries = -values[..., :per_ray]
    else:
        chosen = jnp.broadcast_to(jnp.arange(per_ray), entries.shape)
        next_entry, first_entries = jnp.full(entries.shape[:-1], jnp.inf, dtype), entries
    index = jnp.take_along_axis(kept[..., None, :], chosen, axis=-1)  # (..., R, J) clusters
    vertices = jnp.take(jnp.asarray(scene.clusters.vertices_m, dtype), index, axis=0)
    valid = jnp.take(jnp.asarray(scene.clusters.valid), index, axis=0)  # (..., R, J, S)
    valid = valid & jnp.isfinite(first_entries)[..., None]
    vertices = vertices.reshape(vertices.shape[:-4] + (-1, 3, 3))  # (..., R, J S, 3, 3)
    valid = valid.reshape(valid.shape[:-2] + (-1,))  # (..., R, J S)
    hit = ray_triangles(origin_m[..., None, :], directions, vertices)  # (..., R, J S)
    best = jnp.min(jnp.where(valid, hit, jnp.inf), axis=-1)  # (..., R)
    unsure = jnp.sum(next_entry < jnp.minimum(best, scene.max_range_m), axis=-1)
    distance_m = jnp.where(best <= scene.max_range_m, best, -1.0).astype(dtype)
    return RayCastResult(distance_m, in_range, dropped + unsure.astype(jnp.int32))


def merge_casts(first: RayCastResult, second: RayCastResult) -> RayCastResult:
    """The nearest of two casts of the same rays (-1: a miss in both); counts add up."""
    a = jnp.where(first.distance_m < 0, jnp.inf, first.distance_m)
    b = jnp.where(second.distance_m < 0, jnp.inf, second.distance_m)
    nearest = jnp.minimum(a, b)
    return RayCastResult(jnp.where(jnp.isfinite(nearest), nearest, -1.0).astype(a.dtype),
                         first.in_range + second.in_range,
                         first.culled_in_range + second.culled_in_range)
