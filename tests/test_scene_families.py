"""Shipped scenes and generators: MJCF conventions, family properties, registry, SDF cache."""

import os
import re

import mujoco
import numpy as np
import pytest

from mjquad.scene.families import SHIPPED, generate, shipped_description
from mjquad.scene.forest import ForestParams, place_trunks
from mjquad.scene.mjcf import SceneDescription, box, ground_plane
from mjquad.scene.registry import (SceneError, bake_scene_sdf, list_scenes, load_scene,
                                   scenes_dir)
from mjquad.sdf.grid import FLOAT16_RELATIVE_ERROR

SHIPPED_NAMES = ["forest", "office", "racing", "obstacle_course"]


def test_list_scenes_has_the_four_families():
    assert set(SHIPPED_NAMES) <= set(list_scenes())


@pytest.mark.parametrize("name", SHIPPED_NAMES)
def test_shipped_scene_follows_the_mjcf_conventions(name):
    xml_path = scenes_dir() / f"{name}.xml"
    model = mujoco.MjModel.from_xml_path(str(xml_path))
    assert model.nmat >= 1 and model.nlight >= 1
    assert model.nbody == 1 and model.njnt == 0  # world only, no quadrotor
    assert not np.any(model.geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER)
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    # The shipped MJCF is exactly what its recorded generator parameters produce.
    assert xml_path.read_text() == shipped_description(name).to_mjcf()


@pytest.mark.parametrize("name", SHIPPED_NAMES)
def test_shipped_sdf_is_current_small_and_accurate(name):
    grid, rebaked = bake_scene_sdf(scenes_dir() / f"{name}.xml")
    assert not rebaked, "shipped SDF is stale: run `mjquad scene bake`"
    assert os.path.getsize(scenes_dir() / f"{name}.sdf.npz") < 5 * 2**20
    scene = load_scene(name)
    lo, hi = grid.bounds
    assert np.all(lo <= scene.flight_bounds_lo) and np.all(hi >= scene.flight_bounds_hi)
    points = np.random.default_rng(0).uniform(scene.flight_bounds_lo, scene.flight_bounds_hi,
                                              size=(20000, 3))
    exact = shipped_description(name).primitives().sdf(points)
    bound = grid.spacing_m * np.sqrt(3) / 2 + np.abs(exact) * 2 * FLOAT16_RELATIVE_ERROR + 1e-3
    assert np.all(np.abs(grid.query(points) - exact) <= bound)


def test_shipped_forest_size_spacing_and_radii():
    params = SHIPPED["forest"][1]
    centres, radii = place_trunks(params)
    assert params.size_x_m >= 60 and params.size_y_m >= 40
    assert len(radii) >= 100
    assert radii.min() >= 0.15 and radii.max() <= 0.4
    gaps = (np.linalg.norm(centres[:, None] - centres[None], axis=-1)
            - radii[:, None] - radii[None])
    np.fill_diagonal(gaps, np.inf)
    assert gaps.min() >= 2.0
    scene = load_scene("forest")
    # On a trunk axis the SDF is minus the radius (up to one voxel diagonal).
    axis_points = np.column_stack([centres, np.full(len(radii), 2.0)])
    np.testing.assert_allclose(scene.sdf.query(axis_points), -radii, atol=0.09)


def test_forest_ceiling_option_closes_the_top():
    description = generate("forest", params=ForestParams(size_x_m=10, size_y_m=10, ceiling=True,
                                                         flight_ceiling_m=4.0))
    primitives = description.primitives()
    assert primitives.sdf(np.array([20.0, 20.0, 3.0])) == pytest.approx(1.0)
    assert primitives.sdf(np.array([20.0, 20.0, 4.5])) == pytest.approx(-0.5)


def test_generators_are_seeded():
    for family in ("forest", "office", "racing", "obstacle_course"):
        assert generate(family, seed=5).to_mjcf() == generate(family, seed=5).to_mjcf()
        assert generate(family, seed=5).to_mjcf() != generate(family, seed=6).to_mjcf()


def test_office_hallways_are_1_5_to_2_5_m_wide():
    scene = load_scene("office")
    comment = scene.xml_path.read_text()
    widths = [float(w) for w in re.findall(r"hallway (\d+\.\d+) m", comment)]
    assert len(widths) == 2 and all(1.5 <= w <= 2.5 for w in widths)
    # Along the main hallway's centre line the free half-width never exceeds the hallway's
    # (doors only add space on one side at a time), and it is reached between doors.
    x = np.linspace(-14.0, 14.0, 2000)
    line = np.column_stack([x, np.zeros_like(x), np.full_like(x, 1.5)])
    cross = re.search(r"at x=(-?\d+\.\d+) m", comment)
    keep = np.abs(x - float(cross.group(1))) > widths[1] / 2 + 1.0
    clearance = scene.sdf.query(line[keep])
    assert np.percentile(clearance, 10) == pytest.approx(widths[0] / 2, abs=0.05)


def test_racing_floor_has_openings_to_fly_through():
    family, params = SHIPPED["racing"]
    scene = load_scene("racing")
    z_mid = params.story_height_m + params.slab_thickness_m / 2
    axes = np.meshgrid(np.arange(-14.5, 14.5, 0.1), np.arange(-9.5, 9.5, 0.1), indexing="ij")
    points = np.stack([axes[0], axes[1], np.full_like(axes[0], z_mid)], axis=-1)
    free_area_m2 = np.sum(scene.sdf.query(points) > 0.0) * 0.01
    expected_m2 = params.opening_count * np.prod(params.opening_size_m)
    assert free_area_m2 == pytest.approx(expected_m2, rel=0.1)
    # Two stories: free space under and over the slab.
    assert scene.flight_bounds_hi[2] > 2 * params.story_height_m


def test_obstacle_course_is_compact_with_low_and_hanging_barriers():
    description = shipped_description("obstacle_course")
    extent = np.subtract(description.flight_bounds_hi, description.flight_bounds_lo)
    assert np.prod(extent) <= 16 * 10 * 4 + 1e-9
    names = [geom.name for geom in description.geoms]
    assert any(n.startswith("barrier_low") for n in names)
    assert any(n.startswith("barrier_hanging") for n in names)


def test_unknown_scene_lists_the_available_ones():
    with pytest.raises(SceneError, match="unknown scene 'moon'; available scenes: .*forest"):
        load_scene("moon")


def tiny_scene(crate_x_m: float) -> SceneDescription:
    return SceneDescription("tiny", (ground_plane(3, 3), box("crate", (crate_x_m, 0, 0.5),
                                                             (0.3, 0.3, 0.5), "wall")),
                            (-1.0, -1.0, 0.0), (1.0, 1.0, 1.5), sdf_resolution_m=0.1)


def test_sdf_cache_is_reused_and_rebuilt_when_the_source_changes(tmp_path):
    xml_path = tmp_path / "tiny.xml"
    xml_path.write_text(tiny_scene(0.0).to_mjcf())
    first, rebaked = bake_scene_sdf(xml_path)
    assert rebaked and (tmp_path / "tiny.sdf.npz").is_file()
    again, rebaked = bake_scene_sdf(xml_path)
    assert not rebaked and again.source_hash == first.source_hash
    np.testing.assert_array_equal(again.values, first.values)

    xml_path.write_text(tiny_scene(0.4).to_mjcf())
    moved, rebaked = bake_scene_sdf(xml_path)
    assert rebaked and moved.source_hash != first.source_hash
    assert moved.query(np.array([0.4, 0.0, 0.5])) < 0 < first.query(np.array([0.5, 0.0, 0.5]))
    finer, rebaked = bake_scene_sdf(xml_path, resolution_m=0.05)
    assert rebaked and finer.spacing_m == 0.05


def test_missing_flight_bounds_is_named(tmp_path):
    xml_path = tmp_path / "bare.xml"
    xml_path.write_text('<mujoco><asset><material name="m"/></asset><worldbody>'
                        '<geom type="box" size="1 1 1"/></worldbody></mujoco>')
    with pytest.raises(SceneError, match=r"bare\.xml: missing <custom><numeric name=\"mjquad_flight_bounds\""):
        load_scene(xml_path)
