"""A signed distance field sampled on a regular grid, and its trilinear queries.

The grid stores the signed distance (m) from the centre of every voxel to the nearest obstacle
surface: positive in free space, negative inside obstacles. Queries interpolate trilinearly
between the 8 surrounding voxel centres. A query point outside the grid is clamped onto the grid's
border, so it reads the border value (the world beyond the grid is treated like its border).

The query functions are written once for NumPy and JAX (`xp=numpy` or `xp=jax.numpy`): they use
only indexing and elementwise operations, accept any leading batch dimensions, and are jittable
and vmappable. With NumPy, `sdf_value` on a float32 grid and float64 points runs the same
arithmetic compiled (trilinear.c, bit-identical results, ~5x faster) when the package is built.

Collision test (thesis §3.5, eq. 3.19): the drone collides when `sdf_value(position) < r`, with
`r` the radius of the sphere that encloses the drone.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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


_TRILINEAR_LIBRARY_PATTERN = "libmjquad_sdf*.so"
_trilinear_function = None  # the compiled lookup once loaded; False if the library is missing


def _compiled_trilinear():
    """mjq_sdf_trilinear from the built library, or None when the package was not built."""
    global _trilinear_function
    if _trilinear_function is None:
        candidates = sorted(Path(__file__).resolve().parent.glob(_TRILINEAR_LIBRARY_PATTERN))
        _trilinear_function = False
        if candidates:
            function = ctypes.CDLL(str(candidates[-1])).mjq_sdf_trilinear
            pointer = ctypes.c_void_p
            function.argtypes = [pointer, ctypes.c_int, ctypes.c_int, ctypes.c_int, pointer,
                                 ctypes.c_double, pointer, ctypes.c_ssize_t, pointer]
            function.restype = None
            _trilinear_function = function
    return _trilinear_function or None


def _sdf_value_compiled(values, origin, spacing_m, points):
    """sdf_value for NumPy arrays through trilinear.c, or None where it does not apply (another
    dtype than float32 values and float64 points, or the library is not built)."""
    function = _compiled_trilinear()
    if function is None or not (isinstance(values, np.ndarray) and values.dtype == np.float32
                                and values.ndim == 3 and isinstance(points, np.ndarray)
                                and points.dtype == np.float64 and points.shape[-1:] == (3,)):
        return None
    # float64 origin and spacing are exact conversions of what NumPy would promote them to.
    origin = np.ascontiguousarray(origin, dtype=np.float64).reshape(3)
    values = np.ascontiguousarray(values)
    flat_points = np.ascontiguousarray(points).reshape(-1, 3)  # (P, 3)
    count = flat_points.shape[0]
    out = np.empty(count, dtype=np.float64)
    function(values.ctypes.data, *values.shape, origin.ctypes.data, float(spacing_m),
             flat_points.ctypes.data, count, out.ctypes.data)
    return out.reshape(points.shape[:-1])


def sdf_value(values, origin, spacing_m, points, xp=np):
    """Trilinearly interpolated signed distance (m) at `points` (..., 3) (m); returns (...,)."""
    if xp is np:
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
        np.savez_compressed(
            Path(path),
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
            with np.load(path, allow_pickle=False) as data:
                fields = {name: data[name] for name in data.files}
        except (OSError, ValueError) as error:
            raise SDFFileError(f"{path}: not a readable .npz SDF file ({error})") from error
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
