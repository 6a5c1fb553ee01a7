"""A scene's static triangles bucketed by a uniform grid into fixed-size clusters with bounds.

Built once per scene (NumPy, a fraction of a second for 12k triangles). Each triangle goes to
the grid cell holding its centroid; a cell's triangles are split into clusters of at most
`cluster_size`, padded with invalid slots. Triangles larger than a cell (a floor quad, a wall,
the tall sides of a column) go to coarser grids (cells of `cell_m` times 2, 4, 8, ...: the
first at least as large as the triangle), so they do not swell the bounds of the small ones
around them. Every cluster keeps a bounding sphere and an axis-aligned bounding box of its vertices: a ray
can only hit a cluster's triangles where it passes through both, which is what the JAX caster
culls on (mjquad.backends.mesh_rays).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_CELL_M = 1.0
DEFAULT_CLUSTER_SIZE = 32
# Bounding spheres are grown by this much (m) on top of the exact radius, for float32 rounding.
SPHERE_PADDING_M = 1e-4


@dataclass(frozen=True)
class TriangleClusters:
    """Triangles in clusters of equal size (NumPy float64, world frame, m)."""

    vertices_m: np.ndarray  # (C, S, 3, 3) cluster, slot, corner, xyz; invalid slots all zero
    valid: np.ndarray  # (C, S) bool, False for padding slots
    center_m: np.ndarray  # (C, 3) bounding sphere centres
    radius_m: np.ndarray  # (C,) bounding sphere radii (padded by SPHERE_PADDING_M)
    half_m: np.ndarray  # (C, 3) half extents of the axis-aligned boxes about center_m (exact)

    @property
    def num_clusters(self) -> int:
        return self.vertices_m.shape[0]

    @property
    def cluster_size(self) -> int:
        return self.vertices_m.shape[1]

    @property
    def num_triangles(self) -> int:
        return int(self.valid.sum())


def _chunks(order: np.ndarray, keys: np.ndarray, size: int) -> list[np.ndarray]:
    """Triangle ids `order` (sorted by `keys`) cut at every key change and every `size` ids."""
    groups = []
    starts = np.flatnonzero(np.r_[True, keys[1:] != keys[:-1]])
    ends = np.r_[starts[1:], len(order)]
    for start, end in zip(starts, ends):
        for first in range(start, end, size):
            groups.append(order[first:min(first + size, end)])
    return groups


def cluster_triangles(triangles_m: np.ndarray, cell_m: float = DEFAULT_CELL_M,
                      cluster_size: int = DEFAULT_CLUSTER_SIZE) -> TriangleClusters:
    """Clusters of triangles (T, 3, 3) (corner, xyz; m) by a uniform grid of cells of `cell_m`."""
    triangles = np.asarray(triangles_m, dtype=np.float64)
    if triangles.ndim != 3 or triangles.shape[1:] != (3, 3) or len(triangles) == 0:
        raise ValueError(f"triangles must be (T, 3, 3) with T >= 1, got {triangles.shape}")
    if not (cell_m > 0 and cluster_size >= 1):
        raise ValueError(f"cell_m must be > 0 and cluster_size >= 1, got {cell_m}, "
                         f"{cluster_size}")
    centroid = triangles.mean(axis=1)  # (T, 3)
    extent = np.linalg.norm(triangles - centroid[:, None, :], axis=-1).max(axis=1)  # (T,)
    # A triangle of extent e goes to the grid of level ceil(log2(e / cell_m)) (cells of
    # cell_m 2^level): large triangles share clusters only with triangles of their size.
    level = np.ceil(np.log2(np.maximum(extent / cell_m, 1.0))).astype(np.int64)  # (T,)
    size_m = cell_m * 2.0 ** level
    cell = np.floor((centroid - centroid.min(axis=0)) / size_m[:, None]).astype(np.int64)
    dims = cell.max(axis=0) + 1
    key = ((level * dims[0] + cell[:, 0]) * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    # Within a cell neighbours along x share clusters.
    order = np.lexsort((centroid[:, 0], key))
    groups = _chunks(order, key[order], cluster_size)
    count = len(groups)
    vertices = np.zeros((count, cluster_size, 3, 3))
    valid = np.zeros((count, cluster_size), dtype=bool)
    center = np.zeros((count, 3))
    radius = np.zeros(count)
    half = np.zeros((count, 3))
    for index, ids in enumerate(groups):
        corners = triangles[ids].reshape(-1, 3)
        middle = 0.5 * (corners.min(axis=0) + corners.max(axis=0))
        vertices[index, :len(ids)] = triangles[ids]
        valid[index, :len(ids)] = True
        center[index] = middle
        radius[index] = np.linalg.norm(corners - middle, axis=-1).max() + SPHERE_PADDING_M
        half[index] = 0.5 * (corners.max(axis=0) - corners.min(axis=0))
    return TriangleClusters(vertices, valid, center, radius, half)
