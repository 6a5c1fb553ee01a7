"""Depth rays against a scene's static geoms, many environments per call, in C (static_rays.c).

`StaticRayCaster(model, exclude_body, max_range_m)` prepares, once, the geoms a ray may hit (the
ones mj_ray would test: visible, not on `exclude_body`), their world poses and conservative
bounds; `cast(origins, directions)` (world directions) or `cast_body(origins, rotations,
body_directions)` then casts the rays of N environments in one C call with the GIL released,
split over `nthread` threads. A distance within max_range_m equals mj_ray's exactly
(the same MuJoCo intersection functions on the geoms that survive a conservative culling);
a ray whose nearest hit lies beyond max_range_m, or that hits nothing, reads -1 (geom -1).

Every hittable geom must be welded to the world (obstacles do not move): their poses are taken
once from mj_forward. Models with flexes are refused (mj_ray would test them too).
"""

from __future__ import annotations

import mujoco
import numpy as np

from mjquad.backends.cpu_library import cpu_library

# Padding of the bounding spheres and boxes, on top of the C side's own margin: an absolute
# part (m) and a part relative to the coordinates (far above double rounding).
_BOUND_PADDING_M = 1e-6
_BOUND_PADDING_RELATIVE = 1e-9
# Planes have no bounding sphere (MuJoCo's rbound is 0) but a box, the half-space behind them
# (geom_aabb); height fields are never culled.
_NO_SPHERE_TYPES = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))
_NO_BOX_TYPES = (int(mujoco.mjtGeom.mjGEOM_HFIELD),)
# Capsules and cylinders whose axis is exactly vertical get the C side's one-line upright test
# instead of the image and slab tests (the forests' trunks).
_UPRIGHT_TYPES = (int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_CYLINDER))


class RayModelError(ValueError):
    """The model has something the static ray caster cannot treat exactly like mj_ray."""


def hittable_geoms(model: mujoco.MjModel, exclude_body: int) -> np.ndarray:
    """Ids of the geoms mj_ray tests (geomgroup=None, flg_static=1) minus those of exclude_body."""
    geoms = np.arange(model.ngeom)
    alpha = model.geom_rgba[:, 3].copy()
    if model.nmat:  # a geom with a material takes the material's alpha
        material = model.geom_matid
        alpha = np.where(material >= 0, model.mat_rgba[np.maximum(material, 0), 3], alpha)
    visible = alpha != 0  # mj_ray skips fully transparent geoms (own rgba or material's)
    return geoms[visible & (model.geom_bodyid != exclude_body)].astype(np.int32)


def _check_model(model: mujoco.MjModel, geoms: np.ndarray, exclude_body: int) -> None:
    if model.nflex:
        raise RayModelError(f"model has {model.nflex} flexes; the static ray caster handles "
                            "geoms only")
    moving = geoms[model.body_weldid[model.geom_bodyid[geoms]] != 0]
    if moving.size:
        names = [model.geom(int(i)).name or f"#{int(i)}" for i in moving[:5]]
        raise RayModelError(f"geoms {names} are visible to the rays but not welded to the world "
                            f"(only body {exclude_body} may move); the static ray caster needs "
                            "obstacles that never move")
    sdf_type = int(mujoco.mjtGeom.mjGEOM_SDF)
    if np.any(model.geom_type[geoms] == sdf_type):
        raise RayModelError("model has SDF geoms, which the static ray caster does not handle")


class StaticRayCaster:
    """Rays of many environments against the static geoms of `model`.

    model: the compiled scene (its obstacles welded to the world); exclude_body: the body whose
    geoms the rays ignore (the drone), -1 for none; max_range_m: hits beyond it read -1;
    nthread: threads per call (>= 1).
    """

    def __init__(self, model: mujoco.MjModel, exclude_body: int, max_range_m: float,
                 nthread: int = 1):
        if not (np.isfinite(max_range_m) and max_range_m > 0):
            raise RayModelError(f"max_range_m must be a positive number, got {max_range_m!r}")
        self._library = cpu_library()
        self.model = model
        self.max_range_m = float(max_range_m)
        self.nthread = max(1, int(nthread))
        self.data = mujoco.MjData(model)
        mujoco.mj_forward(model, self.data)  # world poses of the static geoms
        self.geom_ids = hittable_geoms(model, exclude_body)
        _check_model(model, self.geom_ids, exclude_body)
        self._center, self._radius, self._box_lo, self._box_hi = self._bounds()
        self._upright = self._upright_axes()

    def _bounds(self):
        """Bounding spheres (centre (G, 3), radius (G,)) and world boxes (lo, hi (G, 3)), m."""
        model, data, ids = self.model, self.data, self.geom_ids
        position = data.geom_xpos[ids]  # (G, 3)
        rotation = data.geom_xmat[ids].reshape(-1, 3, 3)  # (G, 3, 3) geom -> world
        box_center_local, box_half_local = model.geom_aabb[ids, :3], model.geom_aabb[ids, 3:]
        box_center = position + np.einsum("gij,gj->gi", rotation, box_center_local)
        box_half = np.einsum("gij,gj->gi", np.abs(rotation), box_half_local)
        box_half += _BOUND_PADDING_M + _BOUND_PADDING_RELATIVE * (np.abs(box_center) + box_half)
        radius = model.geom_rbound[ids]
        radius = radius + _BOUND_PADDING_M + _BOUND_PADDING_RELATIVE * (
            radius + np.linalg.norm(position, axis=-1))
        types = model.geom_type[ids]
        radius = np.where(np.isin(types, _NO_SPHERE_TYPES), np.inf, radius)
        box_half = np.where(np.isin(types, _NO_BOX_TYPES)[:, None], np.inf, box_half)
        as_c = np.ascontiguousarray
        return (as_c(position, dtype=np.float64), as_c(radius, dtype=np.float64),
                as_c(box_center - box_half, dtype=np.float64),
                as_c(box_center + box_half, dtype=np.float64))

    def _upright_axes(self):
        """(G, 3): axis x, y and radius (m, padded as the bounds are) of each capsule or
        cylinder whose axis is vertical to the bit, radius -1 for every other geom."""
        model, data, ids = self.model, self.data, self.geom_ids
        axis_z = data.geom_xmat[ids].reshape(-1, 3, 3)[:, :, 2]  # the geom's z axis, world
        upright = np.isin(model.geom_type[ids], _UPRIGHT_TYPES) & (axis_z[:, 0] == 0.0) & \
            (axis_z[:, 1] == 0.0)
        position = data.geom_xpos[ids]
        radius = model.geom_size[ids, 0]
        radius = radius + _BOUND_PADDING_M + _BOUND_PADDING_RELATIVE * (
            radius + np.linalg.norm(position[:, :2], axis=-1))
        return np.ascontiguousarray(np.concatenate(
            [position[:, :2], np.where(upright, radius, -1.0)[:, None]], axis=1), dtype=np.float64)

    def cast(self, origins_m, directions_world, return_geoms: bool = False):
        """Distances (N, R) (m, -1 beyond max_range_m or no hit) of rays from origins (N, 3)
        along unit world directions (N, R, 3); with return_geoms also the hit geom ids (N, R)."""
        origins = _float64(origins_m)
        directions = _float64(directions_world)
        num_envs = origins.shape[0] if origins.ndim == 2 else -1
        if origins.shape != (num_envs, 3) or directions.ndim != 3 or \
                directions.shape[0] != num_envs or directions.shape[2] != 3:
            raise ValueError(f"origins must be (N, 3) and directions (N, R, 3), got "
                             f"{origins.shape} and {directions.shape}")
        return self._cast(origins, directions, None, directions.shape[1], return_geoms)

    def cast_body(self, origins_m, rotations, directions_body, return_geoms: bool = False):
        """As cast, for the same unit body-frame directions (R, 3) in every environment, turned
        to the world by each environment's rotation matrix (N, 3, 3) (body to world)."""
        origins = _float64(origins_m)
        rotations = _float64(rotations)
        directions = _float64(directions_body)
        num_envs = origins.shape[0] if origins.ndim == 2 else -1
        if origins.shape != (num_envs, 3) or rotations.shape != (num_envs, 3, 3) or \
                directions.ndim != 2 or directions.shape[1] != 3:
            raise ValueError(f"origins must be (N, 3), rotations (N, 3, 3) and directions (R, 3), "
                             f"got {origins.shape}, {rotations.shape} and {directions.shape}")
        return self._cast(origins, directions, rotations, directions.shape[0], return_geoms)

    def _cast(self, origins, directions, rotations, num_rays, return_geoms):
        num_envs = origins.shape[0]
        dist = np.empty((num_envs, num_rays), dtype=np.float64)
        geoms = np.empty((num_envs, num_rays), dtype=np.int32) if return_geoms else None
        status = self._library.mjq_cast_static_rays(
            self.model._address, self.data._address, len(self.geom_ids),
            self.geom_ids.ctypes.data, self._center.ctypes.data, self._radius.ctypes.data,
            self._box_lo.ctypes.data, self._box_hi.ctypes.data, self._upright.ctypes.data,
            num_envs, num_rays,
            origins.ctypes.data, directions.ctypes.data,
            None if rotations is None else rotations.ctypes.data, self.max_range_m,
            dist.ctypes.data, None if geoms is None else geoms.ctypes.data, self.nthread)
        if status != 0:
            raise RuntimeError("static ray casting failed: a thread could not start or memory "
                               "ran out")
        return (dist, geoms) if return_geoms else dist


def _float64(array) -> np.ndarray:
    return np.ascontiguousarray(array, dtype=np.float64)
