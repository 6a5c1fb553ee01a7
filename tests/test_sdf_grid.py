"""Grid SDF queries: trilinear exactness, NumPy/JAX parity, gradients, clamping, file format."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjquad.sdf.grid import (FLOAT16_RELATIVE_ERROR, SDFFileError, SDFGrid, sdf_value,
                             sdf_value_and_gradient)

COEFFS = np.array([0.7, -1.3, 0.4])


def linear_grid(shape=(9, 7, 5), spacing_m=0.25, origin=(-1.0, 0.5, 2.0)) -> SDFGrid:
    axes = [origin[d] + spacing_m * np.arange(shape[d]) for d in range(3)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    return SDFGrid(values=points @ COEFFS + 0.3, origin=np.array(origin), spacing_m=spacing_m,
                   source_hash="linear")


def random_inside(grid, count, seed=0):
    lo, hi = grid.bounds
    return np.random.default_rng(seed).uniform(lo, hi, size=(count, 3))


def test_trilinear_reproduces_linear_fields_and_their_gradient():
    grid = linear_grid()
    points = random_inside(grid, 500).reshape(10, 50, 3)
    value, gradient = grid.query_with_gradient(points)
    assert value.shape == (10, 50) and gradient.shape == (10, 50, 3)
    np.testing.assert_allclose(value, points @ COEFFS + 0.3, atol=1e-5)
    np.testing.assert_allclose(gradient, np.broadcast_to(COEFFS, gradient.shape), atol=1e-4)


def test_value_at_voxel_centres_is_the_stored_value():
    grid = linear_grid()
    index = np.array([[0, 0, 0], [8, 6, 4], [3, 2, 1]])
    points = grid.origin + index * grid.spacing_m
    np.testing.assert_allclose(grid.query(points), grid.values[tuple(index.T)], atol=1e-6)


def test_points_outside_clamp_to_the_border():
    grid = linear_grid()
    lo, hi = grid.bounds
    outside = np.array([lo - [3.0, 0.0, 0.0], hi + [0.0, 5.0, 7.0]])
    border = np.array([lo, hi])
    np.testing.assert_allclose(grid.query(outside), grid.query(border), atol=1e-6)


def test_numpy_and_jax_agree_jitted_and_vmapped():
    grid = linear_grid()
    rng = np.random.default_rng(1)
    values = rng.normal(size=grid.shape).astype(np.float32)  # rough field: every corner matters
    lo, hi = grid.bounds
    points = rng.uniform(lo - 0.5, hi + 0.5, size=(64, 3)).astype(np.float32)
    value_np, gradient_np = sdf_value_and_gradient(values, grid.origin, grid.spacing_m, points)

    query = jax.jit(jax.vmap(lambda p: sdf_value_and_gradient(values, grid.origin,
                                                              grid.spacing_m, p, xp=jnp)))
    value_jax, gradient_jax = query(jnp.asarray(points))
    np.testing.assert_allclose(np.asarray(value_jax), value_np, atol=2e-6)
    np.testing.assert_allclose(np.asarray(gradient_jax), gradient_np, atol=2e-5)
    only_value = jax.jit(lambda p: sdf_value(values, grid.origin, grid.spacing_m, p, xp=jnp))
    np.testing.assert_allclose(np.asarray(only_value(points)), value_np, atol=2e-6)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(2)
    grid = linear_grid()
    values = rng.normal(size=grid.shape).astype(np.float32)
    # Points away from cell faces, so the difference stencil stays inside one cell.
    cells = rng.integers(0, np.array(grid.shape) - 1, size=(200, 3))
    points = grid.origin + (cells + rng.uniform(0.1, 0.9, size=(200, 3))) * grid.spacing_m
    _, gradient = sdf_value_and_gradient(values, grid.origin, grid.spacing_m, points)
    step_m = 1e-3 * grid.spacing_m
    for axis in range(3):
        offset = np.zeros(3)
        offset[axis] = step_m
        difference = (sdf_value(values, grid.origin, grid.spacing_m, points + offset)
                      - sdf_value(values, grid.origin, grid.spacing_m, points - offset))
        np.testing.assert_allclose(gradient[:, axis], difference / (2 * step_m), atol=1e-3)


def test_save_load_round_trip_float32_exact_and_float16_bounded(tmp_path):
    grid = linear_grid()
    grid.save(tmp_path / "a.npz", store_dtype=np.float32)
    loaded = SDFGrid.load(tmp_path / "a.npz")
    np.testing.assert_array_equal(loaded.values, grid.values)
    np.testing.assert_array_equal(loaded.origin, grid.origin)
    assert loaded.spacing_m == grid.spacing_m and loaded.source_hash == "linear"

    grid.save(tmp_path / "b.npz")  # float16 by default
    half = SDFGrid.load(tmp_path / "b.npz")
    bound = np.abs(grid.values) * FLOAT16_RELATIVE_ERROR + 1e-7
    assert np.all(np.abs(half.values - grid.values) <= bound)


def test_bounds_and_nbytes():
    grid = linear_grid()
    lo, hi = grid.bounds
    np.testing.assert_allclose(lo, [-1.0, 0.5, 2.0])
    np.testing.assert_allclose(hi, lo + np.array([8, 6, 4]) * 0.25)
    assert grid.nbytes == 9 * 7 * 5 * 4


def test_load_errors_name_the_file_and_field(tmp_path):
    with pytest.raises(SDFFileError, match="does not exist"):
        SDFGrid.load(tmp_path / "missing.npz")
    path = tmp_path / "no_origin.npz"
    np.savez(path, values=np.zeros((2, 2, 2)), spacing_m=0.1, source_hash="x", format_version=1)
    with pytest.raises(SDFFileError, match=r"no_origin\.npz: field 'origin' is missing"):
        SDFGrid.load(path)
    path = tmp_path / "bad_spacing.npz"
    np.savez(path, values=np.zeros((2, 2, 2)), origin=np.zeros(3), spacing_m=-0.1,
             source_hash="x", format_version=1)
    with pytest.raises(SDFFileError, match=r"bad_spacing\.npz: field 'spacing_m' must be > 0, got -0.1"):
        SDFGrid.load(path)
    path = tmp_path / "flat.npz"
    np.savez(path, values=np.zeros((1, 4, 4)), origin=np.zeros(3), spacing_m=0.1,
             source_hash="x", format_version=1)
    with pytest.raises(SDFFileError, match=r"flat\.npz: field 'values'"):
        SDFGrid.load(path)
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(SDFFileError, match="junk.npz"):
        SDFGrid.load(tmp_path / "junk.npz")
