"""Exact signed distance functions of primitive obstacles and of their union.

Primitives: boxes (any rotation), capsules, spheres and half-spaces (planes: a ground plane is
solid below it, a ceiling solid above it). Each function takes points (..., 3) in metres and the
parameters of K primitives, and returns (..., K) signed distances (m, negative inside). The union
of all primitives is the minimum over them; it is exact outside the obstacles and inside a single
primitive (inside overlapping primitives it underestimates the depth, which keeps the sign right).

All functions are generic over the array module `xp` (numpy or jax.numpy), jittable and vmappable.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

# Denominator guard for zero-length capsules (then the capsule is a sphere).
_MIN_SEGMENT_SQUARED_M2 = 1e-12


class ModelGeomError(ValueError):
    """An MJCF world holds a geom the analytic SDF cannot represent."""


def box_sdf(points, center, rotation, half_size, xp=np):
    """Boxes: center (K, 3) m, rotation (K, 3, 3) world-from-box, half_size (K, 3) m -> (..., K)."""
    offset = points[..., None, :] - xp.asarray(center)  # (..., K, 3) in world axes
    local = xp.einsum("...ki,kij->...kj", offset, xp.asarray(rotation))  # (..., K, 3) box axes
    excess = xp.abs(local) - xp.asarray(half_size)  # (..., K, 3)
    outside = xp.linalg.norm(xp.maximum(excess, 0.0), axis=-1)
    inside = xp.minimum(xp.max(excess, axis=-1), 0.0)
    return outside + inside


def capsule_sdf(points, end_a, end_b, radius, xp=np):
    """Capsules from end_a (K, 3) to end_b (K, 3) m with radius (K,) m -> (..., K)."""
    end_a = xp.asarray(end_a)
    segment = xp.asarray(end_b) - end_a  # (K, 3)
    from_a = points[..., None, :] - end_a  # (..., K, 3)
    length_sq = xp.maximum(xp.sum(segment * segment, axis=-1), _MIN_SEGMENT_SQUARED_M2)  # (K,)
    along = xp.clip(xp.sum(from_a * segment, axis=-1) / length_sq, 0.0, 1.0)  # (..., K)
    nearest_offset = from_a - along[..., None] * segment
    return xp.linalg.norm(nearest_offset, axis=-1) - xp.asarray(radius)


def sphere_sdf(points, center, radius, xp=np):
    """Spheres: center (K, 3) m, radius (K,) m -> (..., K)."""
    return xp.linalg.norm(points[..., None, :] - xp.asarray(center), axis=-1) - xp.asarray(radius)


def halfspace_sdf(points, point_on_plane, normal, xp=np):
    """Half-spaces bounded by planes through point_on_plane (K, 3) with unit normal (K, 3).

    The normal points into free space; the solid is behind the plane. A ground at height h is
    point (0, 0, h), normal (0, 0, 1); a ceiling at h is normal (0, 0, -1). Returns (..., K).
    """
    offset = points[..., None, :] - xp.asarray(point_on_plane)  # (..., K, 3)
    return xp.sum(offset * xp.asarray(normal), axis=-1)


@dataclass(frozen=True, eq=False)
class Primitives:
    """A union of primitive obstacles (all arrays float64, metres)."""

    box_center: np.ndarray  # (B, 3)
    box_rotation: np.ndarray  # (B, 3, 3) world-from-box
    box_half_size: np.ndarray  # (B, 3)
    capsule_a: np.ndarray  # (C, 3)
    capsule_b: np.ndarray  # (C, 3)
    capsule_radius: np.ndarray  # (C,)
    sphere_center: np.ndarray  # (S, 3)
    sphere_radius: np.ndarray  # (S,)
    plane_point: np.ndarray  # (P, 3)
    plane_normal: np.ndarray  # (P, 3) unit, pointing into free space

    @classmethod
    def build(cls, boxes=(), capsules=(), spheres=(), planes=()) -> "Primitives":
        """From lists: boxes of (center, rotation 3x3, half_size), capsules of (a, b, radius),
        spheres of (center, radius), planes of (point, normal)."""

        def stack(items, index, shape):
            if not items:
                return np.zeros((0,) + shape)
            return np.asarray([np.asarray(item[index], dtype=np.float64) for item in items])

        normals = stack(planes, 1, (3,))
        if len(normals):
            normals = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
        return cls(
            box_center=stack(boxes, 0, (3,)),
            box_rotation=stack(boxes, 1, (3, 3)),
            box_half_size=stack(boxes, 2, (3,)),
            capsule_a=stack(capsules, 0, (3,)),
            capsule_b=stack(capsules, 1, (3,)),
            capsule_radius=stack(capsules, 2, ()),
            sphere_center=stack(spheres, 0, (3,)),
            sphere_radius=stack(spheres, 1, ()),
            plane_point=stack(planes, 0, (3,)),
            plane_normal=normals,
        )

    @property
    def count(self) -> int:
        return (len(self.box_center) + len(self.capsule_a) + len(self.sphere_center)
                + len(self.plane_point))

    def subset(self, indices) -> "Primitives":
        """The primitives at `indices` of the order boxes, capsules, spheres, planes."""
        indices = np.asarray(indices, dtype=np.int64)
        offsets = np.cumsum([0, len(self.box_center), len(self.capsule_a), len(self.sphere_center),
                             len(self.plane_point)])

        def pick(group):
            local = indices[(indices >= offsets[group]) & (indices < offsets[group + 1])]
            return local - offsets[group]

        box, capsule, sphere, plane = (pick(group) for group in range(4))
        return Primitives(
            box_center=self.box_center[box], box_rotation=self.box_rotation[box],
            box_half_size=self.box_half_size[box], capsule_a=self.capsule_a[capsule],
            capsule_b=self.capsule_b[capsule], capsule_radius=self.capsule_radius[capsule],
            sphere_center=self.sphere_center[sphere], sphere_radius=self.sphere_radius[sphere],
            plane_point=self.plane_point[plane], plane_normal=self.plane_normal[plane],
        )

    def distances(self, points, xp=np):
        """Signed distance (m) to every primitive: points (..., 3) -> (..., K)."""
        parts = []
        if len(self.box_center):
            parts.append(box_sdf(points, self.box_center, self.box_rotation, self.box_half_size, xp))
        if len(self.capsule_a):
            parts.append(capsule_sdf(points, self.capsule_a, self.capsule_b, self.capsule_radius,
                                     xp))
        if len(self.sphere_center):
            parts.append(sphere_sdf(points, self.sphere_center, self.sphere_radius, xp))
        if len(self.plane_point):
            parts.append(halfspace_sdf(points, self.plane_point, self.plane_normal, xp))
        if not parts:
            raise ValueError("the primitive union is empty: it has no SDF")
        return xp.concatenate(parts, axis=-1)

    def sdf(self, points, xp=np):
        """Signed distance (m) of the union at points (..., 3) -> (...,)."""
        return xp.min(self.distances(points, xp), axis=-1)


def static_geom_ids(model: mujoco.MjModel) -> list[int]:
    """Geoms fixed to the world (their body is welded to body 0): the scene's obstacles."""
    return [g for g in range(model.ngeom) if model.body_weldid[model.geom_bodyid[g]] == 0]


def analytic_sdf_from_model(model: mujoco.MjModel, where: str = "model",
                            skip_meshes: bool = False) -> Primitives:
    """Primitive union of the static geoms of a compiled MuJoCo model.

    Planes become half-spaces (solid behind their +z face), boxes, capsules and spheres map
    exactly. Cylinders, ellipsoids and height fields raise ModelGeomError; meshes raise too
    unless `skip_meshes` (the mesh bake handles them).
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    boxes, capsules, spheres, planes = [], [], [], []
    for geom in static_geom_ids(model):
        kind = model.geom_type[geom]
        center = data.geom_xpos[geom].copy()
        rotation = data.geom_xmat[geom].reshape(3, 3).copy()
        size = model.geom_size[geom]
        if kind == mujoco.mjtGeom.mjGEOM_PLANE:
            planes.append((center, rotation[:, 2]))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            boxes.append((center, rotation, size.copy()))
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            axis = rotation[:, 2] * size[1]
            capsules.append((center - axis, center + axis, size[0]))
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            spheres.append((center, size[0]))
        elif kind == mujoco.mjtGeom.mjGEOM_MESH and skip_meshes:
            continue
        else:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"#{geom}"
            kind_name = mujoco.mjtGeom(kind).name.removeprefix("mjGEOM_").lower()
            raise ModelGeomError(
                f"{where}: geom '{name}' has type '{kind_name}', which the analytic SDF does not "
                "support (use box, capsule, sphere, plane, or mesh with the mesh bake)"
            )
    return Primitives.build(boxes, capsules, spheres, planes)
