"""The CPU backend's fast paths compute what they replace: the static ray caster equals mj_ray
(distances and geoms) on every shipped scene and on a scene of every geom type, the drone-only
physics model steps bit for bit like the full scene, and the zero clock changes no state."""

import ctypes

import mujoco
import mujoco.batch
import numpy as np
import pytest

from mjquad.backends.cpu_library import cpu_library
from mjquad.backends.mujoco_cpu import MjQuadVectorEnv, cpu_model, physics_model
from mjquad.backends.static_rays import RayModelError, StaticRayCaster
from mjquad.quad.depth import ray_directions_body
from mjquad.quad.model import build_model, quad_index
from mjquad.scene.registry import flight_bounds, list_scenes, resolve_scene_path
from mjquad.task.observation import rotation_matrix_from_quaternion
from mjquad.world.task_world import load_task_world

RANGE_M = 10.0


def mj_ray_reference(model, data, origins, directions, exclude_body, range_m):
    """mj_ray per ray, hits beyond range_m read as misses: (dist (N, R), geom (N, R))."""
    dist = np.empty(directions.shape[:2])
    geom = np.empty(directions.shape[:2], dtype=np.int32)
    hit = np.zeros(1, dtype=np.int32)
    for i, origin in enumerate(origins):
        for r, direction in enumerate(directions[i]):
            d = mujoco.mj_ray(model, data, origin, direction, None, 1, exclude_body, hit, None)
            dist[i, r], geom[i, r] = (d, hit[0]) if d <= range_m else (-1.0, -1)
    return dist, geom


def random_rotations(rng, count):
    quaternions = rng.normal(size=(count, 4))
    quaternions /= np.linalg.norm(quaternions, axis=-1, keepdims=True)
    return rotation_matrix_from_quaternion(quaternions)  # (count, 3, 3)


def ray_bundles(rng, count):
    """Depth-camera bundles at random attitudes, plus random and axis-aligned directions."""
    body = ray_directions_body()  # (144, 3)
    rotations = random_rotations(rng, count)
    bundles = np.einsum("nij,rj->nri", rotations, body)  # (count, 144, 3)
    scattered = rng.normal(size=(count, 32, 3))
    scattered /= np.linalg.norm(scattered, axis=-1, keepdims=True)
    axes = np.concatenate([np.eye(3), -np.eye(3)])  # parallel to every slab of every box
    axes = np.broadcast_to(axes, (count, 6, 3))
    return np.concatenate([bundles, scattered, axes], axis=1), rotations


@pytest.mark.parametrize("scene", list_scenes())
def test_static_rays_equal_mj_ray_on_every_shipped_scene(scene):
    xml_path = resolve_scene_path(scene)
    model = build_model(xml_path, backend="cpu")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    drone = quad_index(model).body_id
    lo, hi = flight_bounds(mujoco.MjModel.from_xml_path(str(xml_path)), xml_path)
    rng = np.random.default_rng(sum(map(ord, scene)))
    origins = rng.uniform(lo, hi, size=(24, 3))
    origins[0, 2] = 0.0  # on the ground plane
    directions, _ = ray_bundles(rng, len(origins))
    hit_fraction = {}
    for range_m in (2.0, RANGE_M, 1e3):
        caster = StaticRayCaster(model, drone, range_m, nthread=2)
        dist, geom = caster.cast(origins, directions, return_geoms=True)
        want_dist, want_geom = mj_ray_reference(model, data, origins, directions, drone, range_m)
        np.testing.assert_array_equal(dist, want_dist)
        np.testing.assert_array_equal(geom, want_geom)
        hit_fraction[range_m] = np.mean(dist >= 0)
    # Hits within the range, hits beyond it (read as misses) and true misses were all compared.
    # The mixed-world base scene holds only the floor in a volume 8 m high: fewer near hits.
    assert (0.03 if scene == "mixed_random" else 0.05) < hit_fraction[2.0] < hit_fraction[1e3]


GEOM_ZOO = """
<mujoco>
  <asset>
    <mesh name="tetra" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/>
    <material name="clear" rgba="1 1 1 0"/>
    <material name="solid" rgba="1 1 1 1"/>
  </asset>
  <worldbody>
    <geom type="plane" size="20 20 1" pos="0 0 -1"/>
    <geom type="sphere" size="0.6" pos="3 0 0"/>
    <geom type="box" size="0.4 0.7 0.3" pos="0 3 0.5" euler="20 30 40"/>
    <geom type="capsule" size="0.3 0.8" pos="-3 0 0.2" euler="0 70 10"/>
    <geom type="cylinder" size="0.5 0.6" pos="0 -3 0" euler="45 0 0"/>
    <geom type="ellipsoid" size="0.3 0.6 0.9" pos="2 2 1" euler="10 20 30"/>
    <geom type="mesh" mesh="tetra" pos="-2 -2 0.5" euler="0 0 30"/>
    <geom type="mesh" mesh="tetra" pos="2 -2 0.5" material="solid"/>
    <geom type="box" size="0.5 0.5 0.5" pos="-2 2 0" rgba="1 0 0 0"/>
    <geom type="box" size="0.5 0.5 0.5" pos="0 0 2.5" material="clear"/>
    <geom type="box" size="0.3 0.3 0.3" pos="0 0 -0.4" group="4"/>
    <geom type="cylinder" size="0.4 0.5" pos="-3 -3 0.3"/>
    <geom type="capsule" size="0.25 0.6" pos="3 3 0.4"/>
    <body name="drone" pos="0 0 0">
      <freejoint/>
      <geom type="sphere" size="0.2"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_static_rays_equal_mj_ray_for_every_geom_type_and_skip_what_mj_ray_skips():
    model = mujoco.MjModel.from_xml_string(GEOM_ZOO)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    drone = model.body("drone").id
    rng = np.random.default_rng(4)
    origins = rng.uniform(-3.5, 3.5, size=(40, 3))
    origins[:, 2] = rng.uniform(-0.9, 3.0, size=40)
    origins[0] = 0.0  # inside the drone's own (excluded) sphere
    directions, _ = ray_bundles(rng, len(origins))
    caster = StaticRayCaster(model, drone, RANGE_M, nthread=1)
    dist, geom = caster.cast(origins, directions, return_geoms=True)
    want_dist, want_geom = mj_ray_reference(model, data, origins, directions, drone, RANGE_M)
    np.testing.assert_array_equal(dist, want_dist)
    np.testing.assert_array_equal(geom, want_geom)
    hit_types = set(model.geom_type[geom[geom >= 0]].tolist())
    assert hit_types == {int(t) for t in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_SPHERE,
                                          mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CAPSULE,
                                          mujoco.mjtGeom.mjGEOM_CYLINDER,
                                          mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                                          mujoco.mjtGeom.mjGEOM_MESH)}
    # The upright cylinder and capsule (axes vertical to the bit) took the caster's upright test
    # instead of the image and slab tests, and were hit.
    upright = np.flatnonzero(caster._upright[:, 2] >= 0)
    assert caster.geom_ids[upright].tolist() == [11, 12]
    assert {11, 12} <= set(geom[geom >= 0].tolist())
    transparent = [8, 9]  # alpha 0 by rgba and by material
    assert not np.isin(geom, transparent + [model.body_geomadr[drone]]).any()
    assert 10 in geom  # a geom of group 4: mj_ray (geomgroup None) tests every group


def test_moving_obstacles_are_refused_and_the_range_must_be_positive():
    model = mujoco.MjModel.from_xml_string(GEOM_ZOO)
    with pytest.raises(RayModelError, match="not welded to the world"):
        StaticRayCaster(model, -1, RANGE_M)  # the drone's geoms would be obstacles
    with pytest.raises(RayModelError, match="max_range_m"):
        StaticRayCaster(model, model.body("drone").id, 0.0)


def test_body_frame_rays_threads_and_batch_sizes_agree():
    world = load_task_world(["forest_0"])
    model = cpu_model(world)
    drone = quad_index(model).body_id
    rng = np.random.default_rng(5)
    lo, hi = world.context.bounds_lo_m, world.context.bounds_hi_m
    origins = rng.uniform(lo, hi, size=(37, 3))
    rotations = random_rotations(rng, len(origins))
    body = world.context.ray_directions_body
    one = StaticRayCaster(model, drone, RANGE_M, nthread=1)
    two = StaticRayCaster(model, drone, RANGE_M, nthread=2)
    turned = one.cast_body(origins, rotations, body)  # (37, 144)
    np.testing.assert_array_equal(two.cast_body(origins, rotations, body), turned)
    np.testing.assert_array_equal(one.cast_body(origins[5:6], rotations[5:6], body), turned[5:6])
    world_dirs = np.einsum("nij,rj->nri", rotations, body)
    # The same rays up to the rounding of the rotation: distances agree to ~1e-12 m.
    np.testing.assert_allclose(one.cast(origins, world_dirs), turned, rtol=0, atol=1e-9)
    assert np.all((turned == -1.0) | ((turned >= 0.0) & (turned <= RANGE_M)))
    with pytest.raises(ValueError, match="rotations"):
        one.cast_body(origins, rotations[:3], body)


def test_drone_only_physics_model_steps_exactly_like_the_full_scene():
    world = load_task_world(["forest_0"])
    full, drone_only = cpu_model(world), physics_model(world)
    assert drone_only.ngeom < full.ngeom and drone_only.nq == full.nq
    assert drone_only.nplugin == full.nplugin == 1
    states = []
    for model in (full, drone_only):
        batch = mujoco.batch.Batch(model, 8, nthread=1)
        index = quad_index(model)
        qpos, ctrl = batch.bind("qpos"), batch.bind("ctrl")
        qpos[:, index.qpos_slice] = np.concatenate([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0, 0.0]])
        controls = np.random.default_rng(6).uniform(-1, 1, size=(40, 8, 4))
        for control in controls:
            ctrl[:, list(index.actuator_ids)] = control * [10.0, 3.0, 3.0, 3.0] + [8.0, 0, 0, 0]
            batch.step(nstep=2)
        states.append([batch.bind(name).copy() for name in ("qpos", "qvel", "plugin_state")])
    for got, want in zip(states[1], states[0]):
        np.testing.assert_array_equal(got, want)
    assert not np.allclose(states[0][0][:, :3], [0.0, 0.0, 2.0])  # the drones did move


def test_zero_clock_is_scoped_to_the_vector_env_step():
    env = MjQuadVectorEnv(["forest_0"], 2, nthread=1)
    env.reset(seed=1)
    user_clock = ctypes.CFUNCTYPE(ctypes.c_double)(lambda: 0.0)
    mujoco.set_mjcb_time(user_clock)
    try:
        env.step(np.zeros((2, 4)))
        assert mujoco.get_mjcb_time() is user_clock
    finally:
        mujoco.set_mjcb_time(None)
    assert cpu_library().mjq_zero_clock() == 0.0
    env.close()


def test_a_model_without_materials_casts_like_mj_ray():
    model = mujoco.MjModel.from_xml_string("""
        <mujoco><worldbody>
          <geom type="box" pos="3 0 0" size="0.5 2 2"/>
          <geom type="box" pos="0 4 0" size="2 0.5 2" rgba="1 1 1 0"/>
        </worldbody></mujoco>""")
    assert model.nmat == 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    directions = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]])
    origins = np.zeros((1, 3))
    distance = StaticRayCaster(model, -1, RANGE_M).cast(origins, directions)
    expected, _ = mj_ray_reference(model, data, origins, directions, -1, RANGE_M)
    # The box ahead is hit at 2.5 m; the transparent one and empty space read as misses.
    np.testing.assert_array_equal(distance, expected)
    np.testing.assert_allclose(distance[0], [2.5, -1.0, -1.0])
