"""Analytic primitive SDFs and the grid bake: error bounds, signs, culling, limits, MJCF parsing."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjquad.scene.mjcf import SceneDescription, box, ground_plane, vertical_capsule
from mjquad.sdf.analytic import (ModelGeomError, analytic_sdf_from_model, box_sdf,
                                 capsule_sdf)
from mjquad.sdf.bake import BakeParams, SDFMemoryError, bake_primitives, grid_layout
from mjquad.scene.mjcf import quat_to_matrix, yaw_quat

RESOLUTION_M = 0.1
HALF_VOXEL_DIAGONAL_M = RESOLUTION_M * np.sqrt(3) / 2


def small_scene() -> SceneDescription:
    return SceneDescription(
        name="small",
        geoms=(ground_plane(5, 5),
               box("crate", (1.0, 0.5, 0.8), (0.6, 0.3, 0.8), "wall", yaw_rad=0.6),
               vertical_capsule("pole", -1.2, -0.7, 0.0, 2.5, 0.25, "trunk")),
        flight_bounds_lo=(-2.5, -2.0, 0.0), flight_bounds_hi=(2.5, 2.0, 2.5))


def baked_small():
    scene = small_scene()
    primitives = scene.primitives()
    grid = bake_primitives(primitives, scene.flight_bounds_lo, scene.flight_bounds_hi,
                           BakeParams(resolution_m=RESOLUTION_M), "small")
    return primitives, grid


def test_grid_matches_analytic_boxes_and_capsules_within_half_voxel_diagonal():
    primitives, grid = baked_small()
    rng = np.random.default_rng(0)
    lo, hi = grid.bounds
    points = rng.uniform(lo, hi, size=(20000, 3))
    error = np.abs(grid.query(points) - primitives.sdf(points))
    assert error.max() <= HALF_VOXEL_DIAGONAL_M
    # Near the surfaces, where collisions are decided, too.
    near = points[np.abs(primitives.sdf(points)) < 0.3]
    assert len(near) > 500
    assert np.abs(grid.query(near) - primitives.sdf(near)).max() <= HALF_VOXEL_DIAGONAL_M


def test_signs_inside_and_outside():
    primitives, grid = baked_small()
    inside = np.array([[1.0, 0.5, 0.8], [-1.2, -0.7, 1.2], [0.0, 0.0, -0.3]])
    outside = np.array([[0.0, -1.5, 1.5], [-2.0, 1.5, 2.0]])
    assert np.all(grid.query(inside) < 0) and np.all(primitives.sdf(inside) < 0)
    assert np.all(grid.query(outside) > 0) and np.all(primitives.sdf(outside) > 0)
    np.testing.assert_allclose(primitives.sdf(np.array([-1.2, -0.7, 1.2])), -0.25, atol=1e-12)


def test_culled_bake_equals_evaluating_every_primitive():
    primitives, grid = baked_small()
    lo, _ = grid.bounds
    axes = [lo[d] + grid.spacing_m * np.arange(grid.shape[d]) for d in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    brute = np.min(primitives.distances(centres), axis=-1)
    np.testing.assert_allclose(grid.values, brute, atol=1e-6)


def test_numpy_and_jax_analytic_agree():
    primitives, _ = baked_small()
    points = np.random.default_rng(3).uniform(-2, 2, size=(100, 3)).astype(np.float32)
    np.testing.assert_allclose(np.asarray(primitives.sdf(jnp.asarray(points), xp=jnp)),
                               primitives.sdf(points), atol=1e-5)


def test_memory_limit_refuses_with_the_size_in_mb():
    params = BakeParams(resolution_m=0.01, max_memory_mb=100.0)
    with pytest.raises(SDFMemoryError, match=r"needs \d+ MB, above the limit of 100 MB"):
        grid_layout((0, 0, 0), (10, 10, 3), params, "big scene")


def test_model_parsing_equals_the_description():
    scene = small_scene()
    model = mujoco.MjModel.from_xml_string(scene.to_mjcf())
    parsed = analytic_sdf_from_model(model)
    points = np.random.default_rng(4).uniform(-3, 3, size=(1000, 3))
    # The MJCF stores numbers to 6 significant digits.
    np.testing.assert_allclose(parsed.sdf(points), scene.primitives().sdf(points), atol=1e-6)


def test_cylinders_are_refused_by_name():
    xml = """<mujoco><worldbody><geom name="post" type="cylinder" size="0.1 1"/></worldbody>
             </mujoco>"""
    with pytest.raises(ModelGeomError, match="geom 'post' has type 'cylinder'"):
        analytic_sdf_from_model(mujoco.MjModel.from_xml_string(xml), where="x.xml")


coordinate = st.floats(-3.0, 3.0, allow_nan=False)
half = st.floats(0.05, 1.5, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(point=st.tuples(coordinate, coordinate, coordinate), half_size=st.tuples(half, half, half),
       yaw=st.floats(-np.pi, np.pi))
def test_box_sdf_is_distance_to_the_clamped_point(point, half_size, yaw):
    point, half_size = np.array(point), np.array(half_size)
    rotation = quat_to_matrix(yaw_quat(yaw))
    centre = np.array([0.3, -0.2, 0.1])
    local = rotation.T @ (point - centre)
    nearest = np.clip(local, -half_size, half_size)
    outside = np.linalg.norm(local - nearest)
    expected = outside if outside > 0 else -np.min(half_size - np.abs(local))
    value = box_sdf(point, centre[None], rotation[None], half_size[None])[0]
    assert value == pytest.approx(expected, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(point=st.tuples(coordinate, coordinate, coordinate), radius=st.floats(0.05, 1.0),
       t=st.floats(0.0, 1.0))
def test_capsule_sdf_matches_dense_segment_sampling(point, radius, t):
    point = np.array(point)
    a, b = np.array([-1.0, 0.2, 0.0]), np.array([0.5, -0.4, 1.5])
    samples = a + np.linspace(0, 1, 20001)[:, None] * (b - a)
    expected = np.min(np.linalg.norm(samples - point, axis=-1)) - radius
    value = capsule_sdf(point, a[None], b[None], np.array([radius]))[0]
    assert value == pytest.approx(expected, abs=1e-4)
    on_surface = a + t * (b - a)
    assert capsule_sdf(on_surface, a[None], b[None], np.array([radius]))[0] == pytest.approx(-radius)
