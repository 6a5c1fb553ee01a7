"""What an imported world looks like from its triangles: floor, up axis, stray objects, roofs.

The import (mjquad.scene.obj_import) uses these to pick a flight volume that starts at the floor
and leaves out stray geometry, to warn when the file's up axis looks wrong, and to put roofs and
ceilings into the geom group that overview renders hide. All heuristics work on flat triangles
(normal within FLAT_ANGLE_DEG of an axis) binned by height (LEVEL_BIN_M): a floor is a level
carrying much flat area, which is how Blender worlds are built (planes and slabs).

objects: a list of (name, vertices (V, 3) m Z-up, faces (F, 3) int) throughout.
"""

from __future__ import annotations

import math
import re

import numpy as np

FLAT_ANGLE_DEG = 15.0  # a triangle is flat along an axis when its normal is this close to it
LEVEL_BIN_M = 0.1  # height bins of the flat area
FLOOR_SHARE = 0.3  # the floor: the lowest level with this share of the largest level's area
UP_AXIS_RATIO = 3.0  # warn when another axis has this many times the flat area of z
BELOW_FLOOR_TOLERANCE_M = 0.05  # an object whose top is this far below the floor is stray
FAR_GAP_M = 10.0  # an object this far from all others (and FAR_GAP_SHARE of their extent) is stray
FAR_GAP_SHARE = 0.5
ROOF_FLAT_SHARE = 0.7  # roof: this share of its area faces up or down (normals within 60 deg)...
ROOF_MIN_HEIGHT_SHARE = 0.5  # ...its bottom above this share of the floor-to-top height...
ROOF_MIN_COVER = 0.2  # ...and its footprint covers this share of the world's
ROOF_NAME = re.compile(r"roof|ceiling", flags=re.IGNORECASE)
AXES = "xyz"


def triangle_normals_areas(vertices, faces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals (F, 3), areas (F,) m² and centroids (F, 3) m of the triangles."""
    corners = vertices[faces]  # (F, 3, 3)
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    doubled = np.linalg.norm(cross, axis=-1)
    normals = cross / np.maximum(doubled, 1e-300)[:, None]
    return normals, 0.5 * doubled, corners.mean(axis=1)


def flat_levels(objects, axis: int, facing: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Flat area per height level along `axis`: levels (L,) m (bin centres) and areas (L,) m².

    facing: +1 counts triangles facing +axis only, -1 facing -axis only, 0 both.
    """
    cos_flat = math.cos(math.radians(FLAT_ANGLE_DEG))
    heights, areas = [], []
    for _, vertices, faces in objects:
        normals, area, centroids = triangle_normals_areas(vertices, faces)
        along = normals[:, axis] * (facing if facing else 1.0)
        flat = (along >= cos_flat) if facing else (np.abs(along) >= cos_flat)
        heights.append(centroids[flat, axis])
        areas.append(area[flat])
    heights, areas = np.concatenate(heights), np.concatenate(areas)
    if len(heights) == 0:
        return np.zeros(0), np.zeros(0)
    bins = np.round(heights / LEVEL_BIN_M).astype(np.int64)
    levels, inverse = np.unique(bins, return_inverse=True)
    return levels * LEVEL_BIN_M, np.bincount(inverse, weights=areas)


def find_floor(objects) -> float | None:
    """Height (m) of the floor: the lowest upward-facing level carrying at least FLOOR_SHARE of
    the largest such level's area; None when the world has no upward-facing flat area."""
    levels, areas = flat_levels(objects, 2, facing=+1)
    if len(levels) == 0:
        return None
    return float(levels[np.flatnonzero(areas >= FLOOR_SHARE * areas.max())[0]])


def up_axis_warning(objects, y_up: bool) -> str | None:
    """A warning when the largest flat level faces along x or y rather than z, else None."""
    largest = []
    for axis in range(3):
        _, areas = flat_levels(objects, axis)
        largest.append(float(areas.max()) if len(areas) else 0.0)
    axis = int(np.argmax(largest[:2]))
    if largest[axis] <= UP_AXIS_RATIO * largest[2]:
        return None
    advice = ("the file may be Z-up after all: try without --y-up" if y_up else
              "the file may be Y-up (Blender's default export): try --y-up")
    return (f"the up axis looks wrong: the largest flat surface level ({largest[axis]:.1f} m²) "
            f"faces along {AXES[axis]}, the largest facing along z has {largest[2]:.1f} m²; "
            f"{advice}")


def object_boxes(objects) -> tuple[np.ndarray, np.ndarray]:
    """Bounding-box corners lo (N, 3) and hi (N, 3) m of each object."""
    lo = np.stack([vertices[np.unique(faces)].min(axis=0) for _, vertices, faces in objects])
    hi = np.stack([vertices[np.unique(faces)].max(axis=0) for _, vertices, faces in objects])
    return lo, hi


def stray_objects(objects, floor_z: float | None) -> dict[int, str]:
    """index -> why, for objects entirely below the floor or far from all the others."""
    lo, hi = object_boxes(objects)
    stray = {}
    for i in range(len(objects)):
        if floor_z is not None and hi[i, 2] < floor_z - BELOW_FLOOR_TOLERANCE_M:
            stray[i] = (f"below the floor at z = {floor_z:.2f} m (its top is at "
                        f"z = {hi[i, 2]:.2f} m)")
            continue
        others = np.arange(len(objects)) != i
        if not others.any():
            continue
        rest_lo, rest_hi = lo[others].min(axis=0), hi[others].max(axis=0)
        gap = np.maximum(0.0, np.maximum(rest_lo - hi[i], lo[i] - rest_hi))  # (3,)
        distance = float(np.linalg.norm(gap))
        if distance > max(FAR_GAP_M, FAR_GAP_SHARE * float((rest_hi - rest_lo).max())):
            stray[i] = f"{distance:.1f} m away from all other objects"
    return stray


def roof_objects(objects, floor_z: float | None, keep: np.ndarray) -> list[int]:
    """Indices of roofs and ceilings: named so, or flat, high up and wide (module constants).

    keep: bool (N,) objects that define the world's extent (not stray)."""
    lo, hi = object_boxes(objects)
    world_lo, world_hi = lo[keep].min(axis=0), hi[keep].max(axis=0)
    bottom = world_lo[2] if floor_z is None else floor_z
    footprint = float(np.prod(world_hi[:2] - world_lo[:2]))
    roofs = []
    for i, (name, vertices, faces) in enumerate(objects):
        if ROOF_NAME.search(name):
            roofs.append(i)
            continue
        if not keep[i]:
            continue
        normals, area, _ = triangle_normals_areas(vertices, faces)
        flat_share = float(area[np.abs(normals[:, 2]) >= 0.5].sum() / max(area.sum(), 1e-300))
        high = lo[i, 2] >= bottom + ROOF_MIN_HEIGHT_SHARE * (world_hi[2] - bottom)
        cover = float(np.prod(hi[i, :2] - lo[i, :2])) >= ROOF_MIN_COVER * footprint
        if flat_share >= ROOF_FLAT_SHARE and high and cover:
            roofs.append(i)
    return roofs


def default_flight_volume(objects, keep: np.ndarray,
                          floor_z: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The bounding box (lo (3,), hi (3,)) m of the kept objects, starting at the floor."""
    lo, hi = object_boxes(objects)
    lo, hi = lo[keep].min(axis=0), hi[keep].max(axis=0)
    if floor_z is not None and lo[2] < floor_z < hi[2]:
        lo[2] = floor_z
    return lo, hi
