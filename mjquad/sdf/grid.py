"""A signed distance field sampled on a regular grid, and its trilinear queries.

The grid stores the signed distance (m) from the centre of every voxel to the nearest obstacle
surface: positive in free space, negative inside obstacles. Queries interpolate trilinearly
between the 8 surrounding voxel centres. A query point outside the grid is clamped onto the grid's
border, so it reads the border value (the world beyond the grid is treated like its border).

The query functions are written once for NumPy and JAX (`xp=numpy` or `xp=jax.numpy`): they use
only indexing and elementwise operations, accept any leading batch dimensions, and are jittable
and vmappable. With NumPy, `sdf_value` on a float32 grid and float64 points runs the same
arithmetic compiled (trilinear.c, bit-identical results, ~5x faster), and
`furthest_visible_point_compiled` walks the task's lines of sight to the guiding path through the
field (line_of_sight.c, the same point as the array expression). A missing library raises
mjquad.sdf.compiled.SdfLibraryError rather than falling back; `compiled=False` asks for the
array expression.

Collision test (thesis §3.5, eq. 3.19): the drone collides when `sdf_value(position) < r`, with
`r` the radius of the sphere that encloses the drone.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mjquad.fileio import UnreadableFileError, atomic_write, read_npz
from mjquad.sdf.compiled import sdf_function

FILE_FORMAT_VERSION = 1
# Stored values may be float16 to keep shipped files small; the relative rounding error of
# float16 is 2**-11, so a distance d is stored within |d| * 4.9e-4 (5 mm at 10 m).
FLOAT16_RELATIVE_ERROR = 2.0**-11


class SDFFileError(ValueError):
    """A stored SDF file is missing a field or holds an invalid value."""


def _grid_coordinates(values_shape, origin, spacing_m, points, xp):
    """Lower corner voxel index and fractional position inside the cell.

    Returns (i0 (..., 3) int32, t (..., 3) in [0, 1]). Points are clamped onto the grid first.
    """
    upper_index = xp.asarray([n - 1 for n in values_shape], dtype=xp.float32)  # (3,)
    continuous = (points - xp.asarray(origin)) / spacing_m  # (..., 3) in voxel units
    continuous = xp.clip(continuous, 0.0, upper_index)
    # The last cell starts at n-2, so a point on the upper border gets t = 1 in that cell.
    i0 = xp.clip(xp.floor(continuous), 0.0, upper_index - 1.0)
    t = continuous - i0
    return i0.astype(xp.int32), t


def _corner_values(values, i0, xp):
    """The 8 voxel values around each point, as c[a][b][c] with a, b, c in {0, 1} (each (...,)).

    One gather from the flattened grid at base + offset, with the 8 corner offsets on a leading
    axis so that each corner's values come out contiguous (8 fancy-indexed 3-D lookups cost
    several times more).
    """
    nx, ny, nz = values.shape
    index_dtype = xp.int32 if nx * ny * nz < 2**31 else xp.int64
    i0 = i0.astype(index_dtype)
    base = (i0[..., 0] * ny + i0[..., 1]) * nz + i0[..., 2]  # (...,) flat index of corner 000
    offsets = xp.asarray([a * ny * nz + b * nz + c for a in (0, 1) for b in (0, 1) for c in (0, 1)],
                         dtype=index_dtype)  # (8,) ordered a, b, c
    corners = xp.reshape(values, (-1,))[xp.reshape(offsets, (8,) + (1,) * base.ndim) + base]
    return [[[corners[4 * a + 2 * b + c] for c in (0, 1)] for b in (0, 1)] for a in (0, 1)]


def _lerp(low, high, t):
    return low + t * (high - low)


_GRID_ARGTYPES = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p,
                  ctypes.c_double]  # values, nx, ny, nz, origin, spacing
# The compiled functions once looked up (None: not yet).
_trilinear_function = None
_visible_point_function = None


def _compiled_trilinear():
    """mjq_sdf_trilinear from the built library; raises SdfLibraryError naming the file when it
    is missing."""
    global _trilinear_function
    if _trilinear_function is None:
        pointer = ctypes.c_void_p
        _trilinear_function = sdf_function("mjq_sdf_trilinear",
                                           _GRID_ARGTYPES + [pointer, ctypes.c_ssize_t, pointer])
    return _trilinear_function


def _compiled_visible_point():
    """mjq_furthest_visible_point from the built library; raises SdfLibraryError naming the
    file when it is missing."""
    global _visible_point_function
    if _visible_point_function is None:
        pointer, integer, double = ctypes.c_void_p, ctypes.c_int, ctypes.c_double
        _visible_point_function = sdf_function(
            "mjq_furthest_visible_point",
            _GRID_ARGTYPES + [pointer] * 8 + [integer, ctypes.c_ssize_t, double, integer, integer,
                                              double, pointer, integer], integer)
    return _visible_point_function


# Proof bounds of the grids the line-of-sight walk has seen: id(values) -> (weak reference to
# values, bounds (4,)). A grid is read in full once (~50 ms for a scene); the task's grids are
# never changed in place.
_proof_bounds_cache: dict = {}


def _proof_bounds(values: np.ndarray, spacing_m: float) -> np.ndarray:
    """mjq_sdf_proof_bounds of a C-ordered float32 grid (4,): the largest change of the
    interpolant per metre along x, y, z and the slack a proof leaves (m), computed once."""
    key = (id(values), values.ctypes.data, values.shape, float(spacing_m))
    cached = _proof_bounds_cache.get(key)
    if cached is not None and cached[0]() is values:
        return cached[1]
    proof_bounds = sdf_function("mjq_sdf_proof_bounds",
                                [ctypes.c_void_p, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                 ctypes.c_double, ctypes.c_void_p])
    bounds = np.empty(4, dtype=np.float64)
    proof_bounds(values.ctypes.data, *values.shape, float(spacing_m), bounds.ctypes.data)
    for stale in [k for k, (ref, _) in _proof_bounds_cache.items() if ref() is None]:
        del _proof_bounds_cache[stale]
    _proof_bounds_cache[key] = (weakref.ref(values), bounds)
    return bounds


def _compiled_grid(values, origin):
    """(C-ordered float32 values, float64 origin (3,)) for the compiled lookups, or None where
    they do not apply (values not a float32 NumPy grid)."""
    if not (isinstance(values, np.ndarray) and values.dtype == np.float32 and values.ndim == 3):
        return None
    # float64 origin and spacing are exact conversions of what NumPy would promote them to.
    origin = np.ascontiguousarray(origin, dtype=np.float64).reshape(3)
    return np.ascontiguousarray(values), origin


def _sdf_value_compiled(values, origin, spacing_m, points):
    """sdf_value for NumPy arrays through trilinear.c, or None where it does not apply (another
    dtype than float32 values and float64 points). Raises SdfLibraryError when the library is
    missing."""
    grid = _compiled_grid(values, origin)
    if grid is None or not (isinstance(points, np.ndarray) and points.dtype == np.float64
                            and points.shape[-1:] == (3,)):
        return None
    function = _compiled_trilinear()
    values, origin = grid
    flat_points = np.ascontiguousarray(points).reshape(-1, 3)  # (P, 3)
    count = flat_points.shape[0]
    out = np.empty(count, dtype=np.float64)
    function(values.ctypes.data, *values.shape, origin.ctypes.data, float(spacing_m),
             flat_points.ctypes.data, count, out.ctypes.data)
    return out.reshape(points.shape[:-1])


def _float64_arrays(*arrays):
    """The arrays as C-ordered float64 NumPy arrays, or None if one is something else."""
    if not all(isinstance(array, np.ndarray) and array.dtype == np.float64 for array in arrays):
        return None
    return [np.ascontiguousarray(array) for array in arrays]


# Fewer viewers than this per thread are not worth starting a thread for (~20 us).
_MIN_VIEWERS_PER_THREAD = 64


def furthest_visible_point_compiled(values, origin, spacing_m, paths, path_id, viewers_m,
                                    arclength_m, clearance_m, step_m: float, num_targets: int,
                                    num_samples: int, nthread: int = 1):
    """The furthest visible guiding-path point of each viewer, through line_of_sight.c.

    paths: mjquad.track.geometry.PathArrays of P paths (fields (P, S, ...)); path_id: int (N,)
    each viewer's path; viewers_m: (N, 3) float64; arclength_m: (N,) where each walk starts.
    The targets are the path points at arclength_m + k * step_m (k < num_targets, clipped to the
    path, as samples_ahead places them); target k >= 1 is blocked when any of the num_samples
    points j / num_samples (j = 1..M) of the line from the viewer comes closer than clearance_m
    (SDF < clearance_m, or NaN) to an obstacle. Returns (N, 3) m: the last target before the
    first blocked one, exactly the point that furthest_visible_point picks with segment_is_free
    and sdf_value; the walk stops early and skips the samples that the field's Lipschitz bound
    proves clear (line_of_sight.c). Runs on up to nthread threads (the viewers split between
    them, at least _MIN_VIEWERS_PER_THREAD each). `values` must not change in place once used
    here (its bounds are computed once). None where the compiled walk does not apply (other
    dtypes or shapes, a path id out of range); raises SdfLibraryError naming the file when the
    library is missing.
    """
    function = _compiled_visible_point()
    grid = _compiled_grid(values, origin)
    arrays = _float64_arrays(viewers_m, arclength_m, paths.seg_start, paths.seg_vec,
                             paths.seg_len, paths.cum_len)
    if (grid is None or arrays is None or np.ndim(clearance_m) != 0
            or not values.flags.c_contiguous):  # a copy would cost more than it saves
        return None
    viewers_m, arclength_m, seg_start, seg_vec, seg_len, cum_len = arrays
    count = viewers_m.shape[0] if viewers_m.ndim == 2 else -1
    num_paths, num_segments = seg_len.shape if seg_len.ndim == 2 else (0, 0)
    path_id = np.asarray(path_id)
    if (viewers_m.shape != (count, 3) or arclength_m.shape != (count,)
            or path_id.shape != (count,) or path_id.dtype.kind not in "iu"
            or seg_start.shape != (num_paths, num_segments, 3) or seg_vec.shape != seg_start.shape
            or cum_len.shape != (num_paths, num_segments + 1) or num_segments < 1
            or num_targets < 1 or num_samples < 1
            or (count and not (0 <= path_id.min() and path_id.max() < num_paths))):
        return None
    values, origin = grid
    path_id = np.ascontiguousarray(path_id, dtype=np.int32)
    bounds = _proof_bounds(values, spacing_m)
    out = np.empty((count, 3), dtype=np.float64)
    failed = function(values.ctypes.data, *values.shape, origin.ctypes.data, float(spacing_m),
                      bounds.ctypes.data, viewers_m.ctypes.data, arclength_m.ctypes.data,
                      path_id.ctypes.data, seg_start.ctypes.data, seg_vec.ctypes.data,
                      seg_len.ctypes.data, cum_len.ctypes.data, num_segments, count,
                      float(step_m), int(num_targets), int(num_samples), float(clearance_m),
                      out.ctypes.data, max(1, min(int(nthread), count // _MIN_VIEWERS_PER_THREAD)))
    if failed:
        raise MemoryError("line_of_sight.c: out of memory for the line-of-sight walk")
    return out


def sdf_value(values, origin, spacing_m, points, xp=np, compiled: bool = True):
    """Trilinearly interpolated signed distance (m) at `points` (..., 3) (m); returns (...,).

    With NumPy, float32 values and float64 points are looked up by trilinear.c (the same bits;
    SdfLibraryError if the package was not built) unless compiled=False asks for the array
    expression."""
    if xp is np and compiled:
        compiled = _sdf_value_compiled(values, origin, spacing_m, points)
        if compiled is not None:
            return compiled
    values = xp.asarray(values)
    i0, t = _grid_coordinates(values.shape, origin, spacing_m, points, xp)
    c = _corner_values(values, i0, xp)
    tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]
    along_x = [[_lerp(c[0][b][k], c[1][b][k], tx) for k in (0, 1)] for b in (0, 1)]
    along_y = [_lerp(along_x[0][k], along_x[1][k], ty) for k in (0, 1)]
    return _lerp(along_y[0], along_y[1], tz)


def sdf_value_and_gradient(values, origin, spacing_m, points, xp=np):
    """Signed distance (m) and its gradient (m/m) at `points` (..., 3).

    Returns (value (...,), gradient (..., 3)). The gradient is the exact derivative of the
    trilinear interpolant inside the cell that holds the (clamped) point; outside the grid it is
    the slope of the border cell, so it still points away from nearby obstacles.
    """
    values = xp.asarray(values)
    i0, t = _grid_coordinates(values.shape, origin, spacing_m, points, xp)
    c = _corner_values(values, i0, xp)
    tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]

    def bilinear(c00, c01, c10, c11, u, v):
        return _lerp(_lerp(c00, c01, v), _lerp(c10, c11, v), u)

    # Differences across each axis, interpolated over the other two axes.
    d_dx = bilinear(*(c[1][b][k] - c[0][b][k] for b in (0, 1) for k in (0, 1)), ty, tz)
    d_dy = bilinear(*(c[a][1][k] - c[a][0][k] for a in (0, 1) for k in (0, 1)), tx, tz)
    d_dz = bilinear(*(c[a][b][1] - c[a][b][0] for a in (0, 1) for b in (0, 1)), tx, ty)
    gradient = xp.stack([d_dx, d_dy, d_dz], axis=-1) / spacing_m

    along_x = [[_lerp(c[0][b][k], c[1][b][k], tx) for k in (0, 1)] for b in (0, 1)]
    along_y = [_lerp(along_x[0][k], along_x[1][k], ty) for k in (0, 1)]
    value = _lerp(along_y[0], along_y[1], tz)
    return value, gradient


def source_hash(*parts) -> str:
    """Hex SHA-256 of the given source texts and bake parameters (anything JSON-serialisable)."""
    digest = hashlib.sha256()
    for part in parts:
        text = part if isinstance(part, str) else json.dumps(part, sort_keys=True)
        digest.update(text.encode("utf-8"))
        digest.update(b"\0")
    return digest.hexdigest()


@dataclass(frozen=True, eq=False)
class SDFGrid:
    """Signed distance field on a regular grid.

    values: (nx, ny, nz) float32 signed distance (m); negative inside obstacles.
    origin: (3,) world position (m) of the centre of voxel [0, 0, 0].
    spacing_m: voxel edge length (m), the same along x, y and z.
    source_hash: hash of what the field was baked from (MJCF/OBJ text + bake parameters).
    """

    values: np.ndarray  # (nx, ny, nz)
    origin: np.ndarray  # (3,)
    spacing_m: float
    source_hash: str

    def __post_init__(self):
        values = np.asarray(self.values, dtype=np.float32)
        origin = np.asarray(self.origin, dtype=np.float64)
        _check_fields(values, origin, float(self.spacing_m), str(self.source_hash), "SDFGrid")
        object.__setattr__(self, "values", values)
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "spacing_m", float(self.spacing_m))

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo (3,), hi (3,)): world positions (m) of the first and last voxel centres."""
        upper = self.origin + (np.asarray(self.values.shape) - 1) * self.spacing_m
        return self.origin.copy(), upper

    @property
    def nbytes(self) -> int:
        """Memory of the values array in bytes (float32)."""
        return int(self.values.nbytes)

    def query(self, points, xp=np):
        """Signed distance (m) at points (..., 3) (m); returns (...,)."""
        return sdf_value(self.values, self.origin, self.spacing_m, points, xp=xp)

    def query_with_gradient(self, points, xp=np):
        """(signed distance (...,), gradient (..., 3)) at points (..., 3)."""
        return sdf_value_and_gradient(self.values, self.origin, self.spacing_m, points, xp=xp)

    def save(self, path, store_dtype=np.float16) -> None:
        """Write a compressed .npz; values are stored as `store_dtype` (float16 or float32)."""
        store_dtype = np.dtype(store_dtype)
        if store_dtype not in (np.dtype(np.float16), np.dtype(np.float32)):
            raise ValueError(f"SDF store dtype must be float16 or float32, got {store_dtype}")
        if store_dtype == np.float16 and np.abs(self.values).max() > np.finfo(np.float16).max:
            raise ValueError("SDF values exceed the float16 range; save with store_dtype=float32")
        with atomic_write(path, "wb") as stream:  # a killed bake leaves the old file or none
            np.savez_compressed(
                stream,
                values=self.values.astype(store_dtype),
                origin=self.origin,
                spacing_m=np.float64(self.spacing_m),
                source_hash=np.str_(self.source_hash),
                format_version=np.int64(FILE_FORMAT_VERSION),
            )

    @classmethod
    def load(cls, path) -> "SDFGrid":
        """Read a file written by `save`; raises SDFFileError naming the file and the field."""
        path = Path(path)
        if not path.is_file():
            raise SDFFileError(f"{path}: SDF file does not exist")
        try:
            fields = read_npz(path, ".npz SDF file")
        except (OSError, UnreadableFileError) as error:
            raise SDFFileError(str(error)) from None
        for name in ("values", "origin", "spacing_m", "source_hash", "format_version"):
            if name not in fields:
                raise SDFFileError(f"{path}: field '{name}' is missing")
        version = int(fields["format_version"])
        if version != FILE_FORMAT_VERSION:
            raise SDFFileError(
                f"{path}: field 'format_version' is {version}, expected {FILE_FORMAT_VERSION}"
            )
        values = np.asarray(fields["values"], dtype=np.float32)
        origin = np.asarray(fields["origin"], dtype=np.float64)
        spacing_m = float(fields["spacing_m"])
        hash_text = str(fields["source_hash"])
        _check_fields(values, origin, spacing_m, hash_text, str(path))
        return cls(values=values, origin=origin, spacing_m=spacing_m, source_hash=hash_text)


def _check_fields(values, origin, spacing_m, hash_text, where: str) -> None:
    if values.ndim != 3 or min(values.shape) < 2:
        raise SDFFileError(
            f"{where}: field 'values' must be 3-D with at least 2 voxels per axis, "
            f"got shape {values.shape}"
        )
    if not np.all(np.isfinite(values)):
        raise SDFFileError(f"{where}: field 'values' holds {np.sum(~np.isfinite(values))} "
                           "non-finite entries")
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise SDFFileError(f"{where}: field 'origin' must be 3 finite numbers, got {origin}")
    if not (np.isfinite(spacing_m) and spacing_m > 0.0):
        raise SDFFileError(f"{where}: field 'spacing_m' must be > 0, got {spacing_m}")
    if not hash_text:
        raise SDFFileError(f"{where}: field 'source_hash' is empty")
