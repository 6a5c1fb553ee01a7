"""The compiled trilinear lookup behind sdf_value (NumPy) gives the NumPy expression's numbers
bit for bit, inside the grid, on its borders and beyond them."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjquad.sdf.grid as grid


def numpy_expression(values, origin, spacing_m, points):
    """sdf_value with the compiled path switched off."""
    return grid.sdf_value(values, origin, spacing_m, points, compiled=False)


def rough_grid(rng, shape):
    return rng.normal(0.0, 2.0, size=shape).astype(np.float32)  # every corner matters


def test_the_compiled_lookup_is_built_and_used():
    assert grid._compiled_trilinear() is not None
    values = rough_grid(np.random.default_rng(0), (4, 5, 6))
    assert grid._sdf_value_compiled(values, np.zeros(3), 0.5, np.zeros((2, 3))) is not None
    # float32 points or float64 values keep to the NumPy expression.
    assert grid._sdf_value_compiled(values, np.zeros(3), 0.5, np.zeros((2, 3), np.float32)) is None
    assert grid._sdf_value_compiled(values.astype(np.float64), np.zeros(3), 0.5,
                                    np.zeros((2, 3))) is None


def test_bit_identical_to_the_numpy_expression_in_and_around_a_grid():
    rng = np.random.default_rng(1)
    values = rough_grid(rng, (13, 9, 7))
    origin, spacing_m = np.array([-1.3, 0.4, 2.0]), 0.25
    upper = origin + (np.array(values.shape) - 1) * spacing_m
    inside = rng.uniform(origin, upper, size=(500, 3))
    around = rng.uniform(origin - 2.0, upper + 2.0, size=(500, 3))
    voxel_centres = origin + rng.integers(0, values.shape, size=(200, 3)) * spacing_m
    borders = np.concatenate([np.broadcast_to(origin, (1, 3)), np.broadcast_to(upper, (1, 3)),
                              [[np.inf, 0.0, 2.5], [-np.inf, 1.0, 2.5]]])
    points = np.concatenate([inside, around, voxel_centres, borders]).reshape(4, -1, 3)
    got = grid.sdf_value(values, origin, spacing_m, points)
    want = numpy_expression(values, origin, spacing_m, points)
    assert got.shape == (4, points.shape[1]) and got.dtype == want.dtype == np.float64
    np.testing.assert_array_equal(got, want)


def test_bit_identical_on_the_shipped_forest_sdf_and_nan_gives_nan():
    from mjquad.world.task_world import load_task_world

    context = load_task_world(["forest_0"]).context
    rng = np.random.default_rng(2)
    lo, hi = context.bounds_lo_m, context.bounds_hi_m
    points = rng.uniform(lo - 1.0, hi + 1.0, size=(64, 17, 3))
    args = (context.sdf_values, context.sdf_origin_m, context.sdf_spacing_m)
    np.testing.assert_array_equal(grid.sdf_value(*args, points), numpy_expression(*args, points))
    assert np.isnan(grid.sdf_value(*args, np.array([[np.nan, 0.0, 1.0]]))).all()


@settings(max_examples=60, deadline=None)
@given(shape=st.tuples(*[st.integers(2, 6)] * 3), seed=st.integers(0, 2**32 - 1),
       spacing_m=st.floats(0.01, 3.0), offset=st.floats(-50.0, 50.0))
def test_bit_identical_for_any_grid(shape, seed, spacing_m, offset):
    rng = np.random.default_rng(seed)
    values = rough_grid(rng, shape)
    origin = np.full(3, offset)
    extent = (np.array(shape) - 1) * spacing_m
    points = origin + rng.uniform(-0.5, 1.5, size=(50, 3)) * extent
    np.testing.assert_array_equal(grid.sdf_value(values, origin, spacing_m, points),
                                  numpy_expression(values, origin, spacing_m, points))


@pytest.mark.parametrize("spacing_type", [float, np.float64, np.asarray])
def test_spacing_and_origin_types_do_not_change_the_numbers(spacing_type):
    rng = np.random.default_rng(3)
    values = rough_grid(rng, (5, 5, 5))
    origin = [0.1, -0.2, 0.3]  # a list, converted the way NumPy would
    points = rng.uniform(-0.5, 2.5, size=(100, 3))
    spacing_m = spacing_type(0.5)
    np.testing.assert_array_equal(grid.sdf_value(values, origin, spacing_m, points),
                                  numpy_expression(values, origin, spacing_m, points))
