"""Depth rays against a scene's static primitive geoms in JAX, with per-environment culling.

mjx.ray intersects every ray with every geom of the model (148 in the forest: 21k ray-geom
tests per environment and control step). The obstacles never move, so this caster takes their
world poses once (`build_ray_scene`) and, per environment and step, (1) computes each geom's
exact distance from the ray origin (G values, cheap), (2) keeps the `max_candidates` nearest
geoms of each geom type with jax.lax.top_k, and (3) intersects the rays analytically with those
only. A geom whose distance exceeds the ray range cannot give a hit within it, so the result is
exact as long as no more than `max_candidates` geoms of a type lie within range;
`RayCastResult.culled_in_range` counts the in-range geoms that were dropped (0: exact result).
The intersections are written out component by component (mjquad.backends.ray_geometry), and
so are the rotations into the geoms' frames, which geoms on the world's axes skip: an einsum or
a sum over an axis of 3 per ray-geom pair made the casts 6-8x slower on JAX's CPU backend.

Semantics follow mj_ray as mjquad.backends.static_rays (the CPU caster) does: the geoms are the
ones mj_ray tests (static geoms included, every group, not fully transparent, not on the excluded
body: `static_rays.hittable_geoms`); the nearest non-negative hit wins; a ray whose nearest hit
lies beyond max_range_m, or that hits nothing, reads -1. The per-type intersections are MuJoCo's
(engine_ray.c): a plane is hit only from its front side and within its rendered rectangle; a
capsule is its cylinder between the flat ends plus the outer half of each end sphere; a ray
starting inside a sphere, capsule or box reads the distance to where it leaves it.

Supported geom types: plane, sphere, capsule, box (all the shipped scenes use). A model with
other hittable types raises UnsupportedGeomError; `unsupported_geom_types` lets a caller test
first and fall back to mjx.ray.

Precision: the quadratics are solved about the ray's closest approach to the sphere or axis
(no b^2 - ac cancellation), so in float32 the error is that of the float32 inputs (~1e-6 m at
30 m from the world origin) times the hit's conditioning; only rays within a few mm of grazing a
surface exceed 1e-4 m.

The intersection functions (`ray_plane`, `ray_sphere`, `ray_capsule`, `ray_box`) and the
distance bounds are generic over the array module (`xp`: numpy or jax.numpy) and accept leading
batch dimensions; culling (`cast_rays`) needs jax (lax.top_k).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjquad.backends.ray_geometry import (  # noqa: F401  (re-exported for callers)
    BOUND_MARGIN_M,
    MIN_VALUE,
    ray_box,
    ray_capsule,
    ray_plane,
    ray_sphere,
)
from mjquad.backends.static_rays import RayModelError, hittable_geoms

PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
SUPPORTED_TYPES = (PLANE, SPHERE, CAPSULE, BOX)


# Geoms of each type kept per ray origin, by scene (None: all, no culling). Chosen from the most
# geoms within the 10 m range seen along every shipped track's guiding path (0.05 m steps) and
# at 50,000 uniform points of the flight box (counts per type, see tests/test_mjx_rays.py):
#   forest: 27 of 144 capsules -> 32; office: 42 of 53 boxes, racing: 37 of 49 boxes,
#   obstacle_course: all 16 boxes and 5 capsules -> no culling (top_k would save < 20 %).
SCENE_MAX_CANDIDATES = {"forest": 32}


def scene_max_candidates(scene_name: str) -> int | None:
    """Candidates per geom type for a shipped scene (None: no culling, also for other scenes)."""
    return SCENE_MAX_CANDIDATES.get(scene_name)


class UnsupportedGeomError(RayModelError):
    """The model has hittable geoms of a type this caster does not intersect (mesh, ...)."""


# The per-type intersections (ray_plane, ray_sphere, ray_capsule, ray_box) are in ray_geometry.
_RAY_FUNCTIONS = {PLANE: ray_plane, SPHERE: ray_sphere, CAPSULE: ray_capsule, BOX: ray_box}


# ----- distances from a point to a geom (xp-generic, geom frame): culling bounds -----

def distance_to_geom(geom_type: int, point, size, xp=np):
    """Euclidean distance (...,) m from `point` (..., 3) (geom frame; sphere: relative to its
    centre) to a geom of `geom_type` with size (..., 3); 0 inside a solid geom. A ray from the
    point cannot hit the geom at a distance below it."""
    if geom_type == SPHERE:
        return xp.maximum(xp.linalg.norm(point, axis=-1) - size[..., 0], 0.0)
    if geom_type == CAPSULE:
        half_length = size[..., 1]
        axis_z = xp.clip(point[..., 2], -half_length, half_length)
        off_axis = point - xp.stack([xp.zeros_like(axis_z), xp.zeros_like(axis_z), axis_z], -1)
        return xp.maximum(xp.linalg.norm(off_axis, axis=-1) - size[..., 0], 0.0)
    if geom_type == BOX:
        return xp.linalg.norm(xp.maximum(xp.abs(point) - size, 0.0), axis=-1)
    if geom_type == PLANE:
        half = xp.where(size[..., :2] > 0, size[..., :2], xp.inf)
        outside = xp.maximum(xp.abs(point[..., :2]) - half, 0.0)
        return xp.sqrt(xp.sum(outside * outside, axis=-1) + point[..., 2] ** 2)
    raise UnsupportedGeomError(f"no distance for geom type {geom_type}")


# ----- the scene -----

@dataclass(frozen=True)
class GeomGroup:
    """The hittable static geoms of one type (NumPy float64; world frame)."""

    geom_type: int
    geom_ids: np.ndarray  # (G,) model geom ids, increasing
    position_m: np.ndarray  # (G, 3) geom centres
    rotation: np.ndarray  # (G, 3, 3) geom -> world
    size_m: np.ndarray  # (G, 3)
    num_candidates: int  # geoms kept per ray origin, <= G (G: no culling)

    @property
    def culled(self) -> bool:
        return self.num_candidates < len(self.geom_ids)

    @property
    def rotates_rays(self) -> bool:
        """Whether rays must be turned into the geoms' frames: not for spheres, nor for geoms
        whose frame is the world's (the forest's trunks, the office's walls)."""
        return self.geom_type != SPHERE and not np.all(self.rotation == np.eye(3))


@dataclass(frozen=True)
class RayScene:
    """Static geoms grouped by type, and the ray range (m)."""

    groups: tuple  # GeomGroup per geom type present
    max_range_m: float

    @property
    def num_geoms(self) -> int:
        return sum(len(group.geom_ids) for group in self.groups)


def unsupported_geom_types(model: mujoco.MjModel, exclude_body: int,
                           skip_types: tuple = ()) -> list[str]:
    """Names of the hittable geom types (see static_rays.hittable_geoms) this caster lacks,
    leaving out skip_types (geom types another caster handles, e.g. meshes)."""
    types = np.unique(model.geom_type[hittable_geoms(model, exclude_body)])
    return [mujoco.mjtGeom(int(t)).name for t in types
            if int(t) not in SUPPORTED_TYPES and int(t) not in skip_types]


def build_ray_scene(model: mujoco.MjModel, data: mujoco.MjData, exclude_body: int,
                    max_range_m: float, max_candidates: int | None = None,
                    skip_types: tuple = ()) -> RayScene:
    """The hittable geoms of `model` at their poses in `data` (after mj_forward), grouped by type.

    exclude_body: the body whose geoms the rays ignore (the drone), -1 for none; max_range_m:
    hits beyond it read -1; max_candidates: geoms of each type kept per ray origin (None: all,
    no culling); skip_types: geom types left out (cast by another caster, e.g. meshes by
    mjquad.backends.mesh_rays). Raises UnsupportedGeomError for other types than plane, sphere,
    capsule, box and skip_types, and RayModelError for a hittable geom that is not welded to the world.
    """
    if not (np.isfinite(max_range_m) and max_range_m > 0):
        raise RayModelError(f"max_range_m must be a positive number, got {max_range_m!r}")
    if max_candidates is not None and int(max_candidates) < 1:
        raise RayModelError(f"max_candidates must be >= 1 or None, got {max_candidates!r}")
    missing = unsupported_geom_types(model, exclude_body, skip_types)
    if missing:
        handled = [mujoco.mjtGeom(t).name for t in SUPPORTED_TYPES]
        raise UnsupportedGeomError(f"model has hittable geoms of types {missing}; the JAX ray "
                                   f"caster handles {handled}")
    ids = hittable_geoms(model, exclude_body)
    ids = ids[~np.isin(model.geom_type[ids], np.asarray(skip_types, dtype=int))]
    moving = ids[model.body_weldid[model.geom_bodyid[ids]] != 0]
    if moving.size:
        names = [model.geom(int(i)).name or f"#{int(i)}" for i in moving[:5]]
        raise RayModelError(f"geoms {names} are visible to the rays but not welded to the world; "
                            "the JAX ray caster needs obstacles that never move")
    groups = []
    for geom_type in SUPPORTED_TYPES:
        members = ids[model.geom_type[ids] == geom_type]
        if members.size == 0:
            continue
        count = len(members)
        keep = count if max_candidates is None else min(int(max_candidates), count)
        groups.append(GeomGroup(
            geom_type=geom_type,
            geom_ids=members,
            position_m=np.array(data.geom_xpos[members], dtype=np.float64),
            rotation=np.array(data.geom_xmat[members], dtype=np.float64).reshape(-1, 3, 3),
            size_m=np.array(model.geom_size[members], dtype=np.float64),
            num_candidates=keep,
        ))
    return RayScene(groups=tuple(groups), max_range_m=float(max_range_m))


# ----- casting -----

class RayCastResult(NamedTuple):
    """Distances of one cast and how the culling went (JAX arrays)."""

    distance_m: jax.Array  # (..., R) m, -1 beyond max_range_m or no hit
    in_range: jax.Array  # (...,) int32 geoms within the ray range of the origin
    culled_in_range: jax.Array  # (...,) int32 of those dropped by culling (0: result exact)


def _local_frame(group: GeomGroup, origin_m, dtype):
    """Origin in each geom's frame (..., G, 3) (sphere: relative to the centre, world axes)."""
    position = jnp.asarray(group.position_m, dtype)
    offset = origin_m[..., None, :] - position  # (..., G, 3)
    if not group.rotates_rays:
        return offset
    return _into_frames(offset, jnp.asarray(group.rotation, dtype))  # R^T (p - c)


def _into_frames(vectors, rotation):
    """R^T x (..., 3) of world vectors x (..., 3) for rotations R (..., 3, 3) (geom -> world),
    broadcast. Written out component by component: XLA makes an einsum over axes of 3 a
    dot_general per pair, several times slower than the fused products."""
    return jnp.stack([sum(vectors[..., j] * rotation[..., j, i] for j in range(3))
                      for i in range(3)], axis=-1)


def _select(values, indices):
    """values (G, ...) gathered at candidate indices (..., K) -> (..., K, ...)."""
    return jnp.take(values, indices, axis=0)


def _cast_group(group: GeomGroup, origin_m, directions, reach_m):
    """Nearest hit (..., R) (inf: none) of rays with the geoms of one group, and the counts
    (in range, culled in range) (...,)."""
    dtype = origin_m.dtype
    size = jnp.asarray(group.size_m, dtype)  # (G, 3)
    point = _local_frame(group, origin_m, dtype)  # (..., G, 3)
    distance = distance_to_geom(group.geom_type, point, size, jnp) - BOUND_MARGIN_M  # (..., G)
    in_range = jnp.sum(distance <= reach_m[..., None], axis=-1).astype(jnp.int32)
    rotation = jnp.asarray(group.rotation, dtype)  # (G, 3, 3)
    if group.culled:
        _, nearest = jax.lax.top_k(-distance, group.num_candidates)  # (..., K)
        point = jnp.take_along_axis(point, nearest[..., None], axis=-2)  # (..., K, 3)
        size = _select(size, nearest)  # (..., K, 3)
        if group.rotates_rays:
            rotation = _select(rotation, nearest)  # (..., K, 3, 3)
        culled = jnp.maximum(in_range - group.num_candidates, 0)
    else:
        culled = jnp.zeros_like(in_range)
    vec = directions[..., :, None, :]  # (..., R, 1, 3): the ray functions broadcast it over K
    if group.rotates_rays:
        vec = _into_frames(vec, rotation[..., None, :, :, :])  # R^T v, (..., R, K, 3)
    hit = _RAY_FUNCTIONS[group.geom_type](point[..., None, :, :], vec, size[..., None, :, :],
                                          jnp)  # (..., R, K)
    return jnp.min(hit, axis=-1), in_range, culled


def cast_rays(scene: RayScene, origin_m, directions) -> RayCastResult:
    """Cast rays from origin_m (..., 3) along world directions (..., R, 3) (unit for distances
    in m); jittable and vmappable. The arithmetic is in the origin's dtype (float32 by default)."""
    origin_m = jnp.asarray(origin_m)
    if not jnp.issubdtype(origin_m.dtype, jnp.floating):
        origin_m = origin_m.astype(jnp.float32)
    directions = jnp.asarray(directions, origin_m.dtype)
    # A hit at t <= max_range lies within max_range * |vec| of the origin.
    reach_m = scene.max_range_m * jnp.max(jnp.linalg.norm(directions, axis=-1), axis=-1)
    best = jnp.full(directions.shape[:-1], jnp.inf, origin_m.dtype)  # (..., R)
    in_range = jnp.zeros(origin_m.shape[:-1], jnp.int32)
    culled = jnp.zeros(origin_m.shape[:-1], jnp.int32)
    for group in scene.groups:
        nearest, group_in_range, group_culled = _cast_group(group, origin_m, directions, reach_m)
        best = jnp.minimum(best, nearest)
        in_range = in_range + group_in_range
        culled = culled + group_culled
    distance = jnp.where(best <= scene.max_range_m, best, -1.0).astype(origin_m.dtype)
    return RayCastResult(distance, in_range, culled)
