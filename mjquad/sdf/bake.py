"""Bake signed distance fields onto a regular grid, and cache the result by source hash.

Two sources:
- primitives (boxes, capsules, spheres, half-spaces): their exact analytic SDF sampled at the voxel
  centres. The grid is processed in blocks; a block only evaluates the primitives that can be
  nearest to some point in it (SDFs are 1-Lipschitz, so a primitive whose distance at the block
  centre exceeds the best one by more than the block diameter cannot win), which keeps the bake
  fast for hundreds of obstacles and gives the same numbers as evaluating all of them.
- triangle meshes (libigl): the distance is the exact distance to the nearest triangle; the sign
  comes from the generalized winding number of the whole mesh (Jacobson et al. 2013): a point is
  inside when the winding number is above 1/2. This stays robust when the mesh is not watertight
  (small holes, duplicated or flipped faces, many objects in one file). Open sheets that enclose
  nothing (a ground plane exported as one quad, a single wall) have no inside: they act as
  infinitely thin obstacles whose SDF is the unsigned distance to them.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mjquad.sdf.analytic import Primitives
from mjquad.fileio import UnreadableCacheWarning
from mjquad.sdf.grid import SDFGrid, SDFFileError

BYTES_PER_VOXEL = 4  # float32 in memory
BLOCK_VOXELS = 16  # block edge of the culled primitive bake
# Part of every source hash: bump it when the bake's numbers change, so caches are rebuilt.
BAKE_ALGORITHM_VERSION = 2


class SDFMemoryError(ValueError):
    """The requested grid would need more memory than the configured limit."""


@dataclass(frozen=True)
class BakeParams:
    """How to sample an SDF onto a grid."""

    resolution_m: float = 0.1
    """Voxel edge length (m)."""
    padding_m: float = 0.5
    """Free margin added around the requested bounds on every side (m)."""
    max_memory_mb: float = 512.0
    """Refuse to bake a grid whose float32 values need more than this (MB = 2**20 bytes)."""

    def as_dict(self) -> dict:
        return asdict(self)


def grid_layout(lo, hi, params: BakeParams, where: str = "bake"):
    """Origin (3,) and shape (3 ints) of the grid covering [lo - padding, hi + padding].

    Raises SDFMemoryError (naming `where` and the MB) above params.max_memory_mb.
    """
    if not (params.resolution_m > 0.0 and np.isfinite(params.resolution_m)):
        raise ValueError(f"{where}: resolution must be > 0 m, got {params.resolution_m}")
    lo = np.asarray(lo, dtype=np.float64) - params.padding_m
    hi = np.asarray(hi, dtype=np.float64) + params.padding_m
    if np.any(hi <= lo):
        raise ValueError(f"{where}: empty bake bounds lo={lo.tolist()} hi={hi.tolist()}")
    shape = tuple(int(n) for n in np.ceil((hi - lo) / params.resolution_m).astype(int) + 1)
    shape = tuple(max(n, 2) for n in shape)
    megabytes = np.prod(shape, dtype=np.float64) * BYTES_PER_VOXEL / 2**20
    if megabytes > params.max_memory_mb:
        raise SDFMemoryError(
            f"{where}: a {shape[0]}x{shape[1]}x{shape[2]} grid at {params.resolution_m} m needs "
            f"{megabytes:.0f} MB, above the limit of {params.max_memory_mb:.0f} MB; use a coarser "
            "resolution or raise max_memory_mb"
        )
    return lo, shape


def voxel_centres(origin, spacing_m, index_lo, index_hi):
    """World positions (m) of voxels index_lo <= i < index_hi: (nx, ny, nz, 3)."""
    axes = [origin[d] + spacing_m * np.arange(index_lo[d], index_hi[d]) for d in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def sample_primitives(primitives: Primitives, origin, spacing_m, shape) -> np.ndarray:
    """Exact union SDF at every voxel centre, (nx, ny, nz) float32, by culled blocks."""
    shape = np.asarray(shape)
    values = np.empty(tuple(shape), dtype=np.float32)
    block_counts = -(-shape // BLOCK_VOXELS)
    block_lo = np.stack(np.meshgrid(*[np.arange(n) * BLOCK_VOXELS for n in block_counts],
                                    indexing="ij"), axis=-1).reshape(-1, 3)  # (nb, 3)
    block_hi = np.minimum(block_lo + BLOCK_VOXELS, shape)
    block_centre = origin + spacing_m * (block_lo + block_hi - 1) / 2.0  # (nb, 3)
    block_half_diagonal = spacing_m * np.linalg.norm(block_hi - 1 - block_lo, axis=-1) / 2.0
    distance_at_centre = primitives.distances(block_centre)  # (nb, K)
    best = distance_at_centre.min(axis=-1, keepdims=True)
    candidates = distance_at_centre <= best + 2.0 * block_half_diagonal[:, None] + 1e-9
    for b in range(len(block_lo)):
        points = voxel_centres(origin, spacing_m, block_lo[b], block_hi[b])
        nearby = primitives.subset(np.flatnonzero(candidates[b]))
        lo, hi = block_lo[b], block_hi[b]
        values[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]] = nearby.sdf(points)
    return values


def bake_primitives(primitives: Primitives, lo, hi, params: BakeParams, source_hash: str,
                    where: str = "bake") -> SDFGrid:
    """SDFGrid of a primitive union over the box [lo, hi] (m) plus padding."""
    origin, shape = grid_layout(lo, hi, params, where)
    values = sample_primitives(primitives, origin, params.resolution_m, shape)
    return SDFGrid(values=values, origin=origin, spacing_m=params.resolution_m,
                   source_hash=source_hash)


def mesh_signed_distance(objects, points) -> np.ndarray:
    """Signed distance (m) of points (N, 3) to triangle meshes.

    objects: list of (vertices (V, 3) m, faces (F, 3)), one per object of the scene. The distance
    is to the nearest triangle of any object; a point is inside when, for some object, it lies in
    that object's bounding box and that object's winding number there is above 1/2. Taking the
    winding number per object keeps one object's open sheet (a ground quad) from flipping the
    sign inside another.
    """
    import igl  # imported here: only mesh scenes need it

    points = np.ascontiguousarray(points, dtype=np.float64)
    all_vertices = np.concatenate([np.asarray(v, dtype=np.float64) for v, _ in objects])
    offsets = np.cumsum([0] + [len(v) for v, _ in objects[:-1]])
    all_faces = np.concatenate([np.asarray(f, dtype=np.int64) + o
                                for (_, f), o in zip(objects, offsets)])
    distance = np.abs(igl.signed_distance(points, all_vertices, all_faces,
                                          sign_type=igl.SIGNED_DISTANCE_TYPE_UNSIGNED)[0])
    inside = np.zeros(len(points), dtype=bool)
    for vertices, faces in objects:
        vertices = np.ascontiguousarray(vertices, dtype=np.float64)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        in_box = np.flatnonzero(np.all((points >= lo) & (points <= hi), axis=1))
        if len(in_box) == 0:
            continue
        winding = igl.fast_winding_number(vertices, np.ascontiguousarray(faces, dtype=np.int64),
                                          points[in_box])
        inside[in_box[winding > 0.5]] = True
    return np.where(inside, -distance, distance)


def sample_mesh(objects, origin, spacing_m, shape) -> np.ndarray:
    """Mesh SDF at every voxel centre, (nx, ny, nz) float32, in slabs along x to bound memory."""
    values = np.empty(tuple(shape), dtype=np.float32)
    slab = max(1, int(2_000_000 // (shape[1] * shape[2])))
    for x0 in range(0, shape[0], slab):
        x1 = min(x0 + slab, shape[0])
        points = voxel_centres(origin, spacing_m, (x0, 0, 0), (x1, shape[1], shape[2]))
        values[x0:x1] = mesh_signed_distance(objects, points.reshape(-1, 3)).reshape(
            points.shape[:3])
    return values


def bake(lo, hi, params: BakeParams, source_hash: str, primitives: Primitives | None = None,
         meshes: list[tuple[np.ndarray, np.ndarray]] | None = None,
         where: str = "bake") -> SDFGrid:
    """SDFGrid of the union of primitives and mesh objects [(vertices (V, 3) m, faces (F, 3))]."""
    if (primitives is None or primitives.count == 0) and not meshes:
        raise ValueError(f"{where}: nothing to bake, the scene has no obstacles")
    origin, shape = grid_layout(lo, hi, params, where)
    values = None
    if primitives is not None and primitives.count:
        values = sample_primitives(primitives, origin, params.resolution_m, shape)
    if meshes:
        mesh_values = sample_mesh(meshes, origin, params.resolution_m, shape)
        values = mesh_values if values is None else np.minimum(values, mesh_values)
    return SDFGrid(values=values, origin=origin, spacing_m=params.resolution_m,
                   source_hash=source_hash)


def load_or_bake(path, expected_hash: str, bake_fn, store_dtype=np.float16,
                 verbose: bool = False, force: bool = False) -> tuple[SDFGrid, bool]:
    """Load the SDF at `path` if its source hash matches, else call bake_fn() and save it.

    A file that cannot be read (truncated, corrupt, wrong fields) counts as missing: it is baked
    again, with a one-line warning naming it. force: bake even when the file is current (the old
    file stays in place until the new one is complete). Returns (grid, rebaked). When `path` is
    not writable the fresh grid is returned unsaved.
    """
    path = Path(path)
    if path.is_file() and not force:
        try:
            grid = SDFGrid.load(path)
        except SDFFileError as error:
            warnings.warn(f"{error}; baking it again", UnreadableCacheWarning, stacklevel=2)
            grid = None
        if grid is not None and grid.source_hash == expected_hash:
            return grid, False
    start_s = time.perf_counter()
    grid = bake_fn()
    # Round through the stored dtype so a fresh bake and a later load give identical numbers.
    grid = SDFGrid(values=grid.values.astype(store_dtype), origin=grid.origin,
                   spacing_m=grid.spacing_m, source_hash=grid.source_hash)
    if verbose:
        print(f"baked {path.name}: {grid.shape} voxels, {grid.nbytes / 2**20:.1f} MB, "
              f"{time.perf_counter() - start_s:.2f} s")
    try:
        grid.save(path, store_dtype=store_dtype)
    except OSError:
        pass
    return grid, True
