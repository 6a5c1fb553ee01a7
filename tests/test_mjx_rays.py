"""The JAX ray caster (mjquad.backends.mjx_rays) against MuJoCo's mj_ray and the CPU caster.

Float32 casts are compared with float64 references cast from the same float32-rounded origins
and directions: what remains is the float32 rounding of the scene (geom poses up to ~35 m from
the world origin) and of the arithmetic, measured below 5.3e-5 m on 43,200 random rays per
shipped scene; the bound is 1e-4 m. Float64 casts (jax.enable_x64) agree with mj_ray to 1e-9 m.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import mjquad  # noqa: F401  (loads the CTBR plugin the scene models reference)
from mjquad.backends.mjx_rays import (
    BOUND_MARGIN_M,
    SPHERE,
    UnsupportedGeomError,
    build_ray_scene,
    cast_rays,
    distance_to_geom,
    ray_box,
    ray_sphere,
    scene_max_candidates,
    unsupported_geom_types,
)
from mjquad.backends.static_rays import RayModelError, StaticRayCaster, hittable_geoms
from mjquad.quad.model import build_model, quad_index
from mjquad.world.task_world import load_task_world
from mjquad.track import list_tracks

MAX_RANGE_M = 10.0
FLOAT32_TOLERANCE_M = 1e-4
SCENE_TRACKS = {"forest": "forest_0", "office": "office_0", "racing": "racing_0",
                "obstacle_course": "obstacle_course_0"}

# A scene with one geom of each supported type, an excluded moving body, a transparent box and
# a box whose faces are axis aligned (for rays parallel to them).
HAND_MADE_XML = """
<mujoco>
  <asset><material name="clear" rgba="1 1 1 0"/></asset>
  <worldbody>
    <geom name="floor" type="plane" size="6 5 1" pos="0 0 0"/>
    <geom name="ceiling" type="plane" size="0 0 1" pos="0 0 6" euler="180 0 0"/>
    <geom name="ball" type="sphere" size="0.7" pos="2 1 1.5"/>
    <geom name="pole" type="capsule" size="0.3 1.2" pos="-2 1 2" euler="20 35 0"/>
    <geom name="upright" type="capsule" size="0.25 1.0" pos="0 -2 2"/>
    <geom name="crate" type="box" size="0.5 0.8 0.4" pos="1 -1 3" euler="10 -25 40"/>
    <geom name="block" type="box" size="1 0.5 0.75" pos="-1 2.5 1"/>
    <geom name="glass" type="box" size="3 3 0.05" pos="0 0 4.5" material="clear"/>
    <body name="drone" pos="0 0 2">
      <freejoint/>
      <geom name="frame" type="sphere" size="0.2"/>
    </body>
  </worldbody>
</mujoco>
"""
HAND_MADE_BOX_LO = np.array([-5.0, -4.0, 0.2])
HAND_MADE_BOX_HI = np.array([5.0, 4.0, 5.8])


def _forward(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return data


@pytest.fixture(scope="module")
def hand_made():
    model = mujoco.MjModel.from_xml_string(HAND_MADE_XML)
    drone = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "drone")
    return model, _forward(model), drone


_SHIPPED = {}


def shipped(scene_name):
    """(model, data, drone body, ray directions (144, 3) body frame, world) of a shipped scene."""
    if scene_name not in _SHIPPED:
        world = load_task_world([SCENE_TRACKS[scene_name]])
        model = build_model(world.scene.xml_path, world.platform, backend="mjx",
                            camera=world.camera, timestep_s=world.config.physics_dt_s)
        _SHIPPED[scene_name] = (model, _forward(model), quad_index(model).body_id,
                                np.asarray(world.context.ray_directions_body), world)
    return _SHIPPED[scene_name]


def mj_ray_reference(model, data, exclude_body, origins, directions):
    """(N, R) mj_ray distances in float64, -1 beyond MAX_RANGE_M or no hit."""
    geom_id = np.zeros(1, np.int32)
    out = np.empty(directions.shape[:2])
    for n, origin in enumerate(np.asarray(origins, np.float64)):
        for r, vec in enumerate(np.asarray(directions[n], np.float64)):
            out[n, r] = mujoco.mj_ray(model, data, origin, vec, None, 1, exclude_body, geom_id)
    return np.where(out > MAX_RANGE_M, -1.0, out)


def random_rays(rng, lo, hi, directions_body, count):
    """float32 origins (N, 3) uniform in [lo, hi] and world directions (N, R, 3) of random
    attitudes, both as the float32 values a float32 cast sees."""
    origins = rng.uniform(lo, hi, (count, 3)).astype(np.float32)
    rotations = Rotation.random(count, random_state=rng.integers(1 << 31)).as_matrix()
    directions = np.einsum("nij,rj->nri", rotations, directions_body).astype(np.float32)
    return origins, directions


def cast(scene, origins, directions):
    return jax.jit(lambda o, v: cast_rays(scene, o, v))(jnp.asarray(origins),
                                                       jnp.asarray(directions))


def assert_same_depths(result, reference, tolerance):
    result = np.asarray(result, np.float64)
    np.testing.assert_array_equal(result < 0, reference < 0, err_msg="hit / miss differ")
    np.testing.assert_allclose(result, reference, rtol=0, atol=tolerance)


# ----- shipped scenes -----

@pytest.mark.parametrize("scene_name", list(SCENE_TRACKS))
def test_shipped_scene_matches_cpu_caster_float32(scene_name):
    model, data, drone, directions_body, world = shipped(scene_name)
    origins, directions = random_rays(np.random.default_rng(1), world.scene.flight_bounds_lo,
                                      world.scene.flight_bounds_hi, directions_body, 100)
    reference = StaticRayCaster(model, drone, MAX_RANGE_M).cast(origins, directions)
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M, scene_max_candidates(scene_name))
    result = cast(scene, origins, directions)
    assert result.distance_m.dtype == jnp.float32
    assert_same_depths(result.distance_m, reference, FLOAT32_TOLERANCE_M)
    assert int(np.max(result.culled_in_range)) == 0
    assert 0.4 < np.mean(reference > 0) <= 1.0  # the rays do hit things


def test_shipped_scene_matches_mj_ray_float64():
    model, data, drone, directions_body, world = shipped("obstacle_course")
    origins, directions = random_rays(np.random.default_rng(2), world.scene.flight_bounds_lo,
                                      world.scene.flight_bounds_hi, directions_body, 10)
    reference = mj_ray_reference(model, data, drone, origins, directions)
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M)
    with jax.enable_x64(True):
        result = cast(scene, np.float64(origins), np.float64(directions))
        assert result.distance_m.dtype == jnp.float64
        assert_same_depths(result.distance_m, reference, 1e-9)


def test_culling_with_enough_candidates_is_exact_and_counts_overflow():
    model, data, drone, directions_body, world = shipped("forest")
    origins, directions = random_rays(np.random.default_rng(3), world.scene.flight_bounds_lo,
                                      world.scene.flight_bounds_hi, directions_body, 64)
    full = cast(build_ray_scene(model, data, drone, MAX_RANGE_M), origins, directions)
    culled = cast(build_ray_scene(model, data, drone, MAX_RANGE_M, 32), origins, directions)
    assert int(np.max(culled.in_range)) <= 32 + 1  # 32 capsules + the floor
    np.testing.assert_array_equal(np.asarray(culled.distance_m), np.asarray(full.distance_m))
    np.testing.assert_array_equal(np.asarray(culled.in_range), np.asarray(full.in_range))
    np.testing.assert_array_equal(np.asarray(culled.culled_in_range), 0)
    # Too few candidates: every in-range capsule past the 4 nearest is reported dropped.
    few = cast(build_ray_scene(model, data, drone, MAX_RANGE_M, 4), origins, directions)
    capsules_in_range = np.asarray(full.in_range) - 1
    np.testing.assert_array_equal(np.asarray(few.culled_in_range),
                                  np.maximum(capsules_in_range - 4, 0))


def test_in_range_count_covers_every_hit_geom():
    model, data, drone, directions_body, world = shipped("racing")
    origins, directions = random_rays(np.random.default_rng(4), world.scene.flight_bounds_lo,
                                      world.scene.flight_bounds_hi, directions_body, 32)
    _, geoms = StaticRayCaster(model, drone, MAX_RANGE_M).cast(origins, directions,
                                                               return_geoms=True)
    result = cast(build_ray_scene(model, data, drone, MAX_RANGE_M), origins, directions)
    hit_counts = [len(np.unique(row[row >= 0])) for row in geoms]
    assert np.all(np.asarray(result.in_range) >= hit_counts)
    assert np.all(np.asarray(result.in_range) <= len(hittable_geoms(model, drone)))


def _overflowing_groups(scene, points):
    """(N,) number of geom types with more geoms within range of each point (N, 3) than the
    culling keeps (NumPy, the same bounds as cast_rays)."""
    overflowing = np.zeros(len(points), np.int64)
    for group in scene.groups:
        offset = points[:, None, :] - group.position_m  # (N, G, 3)
        local = offset if group.geom_type == SPHERE else \
            np.einsum("ngj,gji->ngi", offset, group.rotation)
        distance = distance_to_geom(group.geom_type, local, group.size_m, np) - BOUND_MARGIN_M
        count = np.sum(distance <= scene.max_range_m, axis=-1)  # (N,)
        overflowing += count > group.num_candidates
    return overflowing


@pytest.mark.parametrize("scene_name", list(SCENE_TRACKS))
def test_scene_candidates_cover_every_track_and_the_flight_box(scene_name):
    """No point of a guiding path (0.1 m steps) or of the flight box has more geoms of one type
    within range than the scene's culling keeps."""
    model, data, drone, _, world = shipped(scene_name)
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M, scene_max_candidates(scene_name))
    names = list_tracks(scene_name)
    points = [np.random.default_rng(5).uniform(world.scene.flight_bounds_lo,
                                                world.scene.flight_bounds_hi, (5000, 3))]
    bank = load_task_world(names).bank
    for track in range(len(names)):
        vertices = np.asarray(bank.path.points[track])  # (P, 3), padded by repeats
        for start, end in zip(vertices[:-1], vertices[1:]):
            steps = max(2, int(np.linalg.norm(end - start) / 0.1))
            points.append(start + np.linspace(0.0, 1.0, steps)[:, None] * (end - start))
    np.testing.assert_array_equal(_overflowing_groups(scene, np.concatenate(points)), 0)


# ----- a hand-made scene with each geom type -----

def test_hand_made_scene_matches_mj_ray(hand_made):
    """Random origins anywhere in the room (some inside geoms), uniform random directions."""
    model, data, drone = hand_made
    rng = np.random.default_rng(6)
    origins = rng.uniform(HAND_MADE_BOX_LO, HAND_MADE_BOX_HI, (40, 3)).astype(np.float32)
    directions = rng.normal(size=(40, 64, 3))
    directions = (directions / np.linalg.norm(directions, axis=-1, keepdims=True))
    directions = directions.astype(np.float32)
    reference = mj_ray_reference(model, data, drone, origins, directions)
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M)
    assert_same_depths(cast(scene, origins, directions).distance_m, reference,
                       FLOAT32_TOLERANCE_M)
    with jax.enable_x64(True):
        exact = cast(build_ray_scene(model, data, drone, MAX_RANGE_M), np.float64(origins),
                     np.float64(directions))
        assert_same_depths(exact.distance_m, reference, 1e-9)


def test_hand_made_excluded_body_transparent_geom_and_range(hand_made):
    model, data, drone = hand_made
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M)
    origin = np.array([[0.0, 0.0, 2.0]], np.float32)  # inside the drone's own sphere
    up = np.array([[[0.0, 0.0, 1.0]]], np.float32)  # through the transparent glass
    down = np.array([[[0.0, 0.0, -1.0]]], np.float32)
    assert float(cast(scene, origin, up).distance_m[0, 0]) == pytest.approx(4.0, abs=1e-6)
    assert float(cast(scene, origin, down).distance_m[0, 0]) == pytest.approx(2.0, abs=1e-6)
    short = build_ray_scene(model, data, drone, 3.0)
    assert float(cast(short, origin, up).distance_m[0, 0]) == -1.0  # ceiling beyond range
    assert float(cast(short, origin, down).distance_m[0, 0]) == pytest.approx(2.0, abs=1e-6)


def test_rays_parallel_to_box_faces(hand_made):
    """Axis-aligned rays along the faces of the block (half sizes 1, 0.5, 0.75 at (-1, 2.5, 1)):
    inside the face rectangle, on its edge and just outside it."""
    model, data, drone = hand_made
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M)
    origins = np.array([[-4.0, 2.5, 1.0], [-4.0, 2.0, 1.0], [-4.0, 3.0, 1.75],
                        [-4.0, 1.999, 1.0], [-1.0, 2.5, 0.2], [-1.0, 2.0, 0.25],
                        [-1.0, 2.5, 1.76], [1.0, 2.5, 1.0]], np.float32)
    directions = np.array([[[1.0, 0.0, 0.0]]] * 4 + [[[0.0, 0.0, 1.0]]] * 2 +
                          [[[0.0, 0.0, -1.0]], [[-1.0, 0.0, 0.0]]], np.float32)
    reference = mj_ray_reference(model, data, drone, origins, directions)
    result = np.asarray(cast(scene, origins, directions).distance_m)
    np.testing.assert_allclose(result[:, 0], reference[:, 0], atol=1e-6)
    np.testing.assert_allclose(result[[0, 1, 2, 7], 0], [2.0, 2.0, 2.0, 1.0], atol=1e-6)


@pytest.mark.parametrize("offset_fraction", [0.999, 0.9999, 1.001])
def test_grazing_the_upright_capsule(hand_made, offset_fraction):
    """Rays along +x passing the upright capsule (radius 0.25, half length 1, at (0, -2, 2)) at
    offset_fraction of its radius from the axis: on the cylinder and over the top cap."""
    model, data, drone = hand_made
    scene = build_ray_scene(model, data, drone, MAX_RANGE_M)
    offset = 0.25 * offset_fraction
    cap_centre_z = 3.0
    origins = np.array([[-3.0, -2.0 + offset, 2.0], [-3.0, -2.0, cap_centre_z + offset]])
    directions = np.array([[[1.0, 0.0, 0.0]], [[1.0, 0.0, 0.0]]])
    half_chord = np.sqrt(max(0.25 ** 2 - offset ** 2, 0.0))
    expected = 3.0 - half_chord if offset_fraction < 1 else -1.0
    reference = mj_ray_reference(model, data, drone, origins, directions)
    np.testing.assert_allclose(reference[:, 0], [expected, expected], atol=1e-9)
    result = np.asarray(cast(scene, np.float32(origins), np.float32(directions)).distance_m)
    # Near tangency dt/d(offset) = offset / half_chord: float32 rounding of the offset (~1e-7 m)
    # becomes up to ~1e-5 m here.
    np.testing.assert_allclose(result[:, 0], [expected, expected], atol=FLOAT32_TOLERANCE_M)


# ----- the intersection functions on their own -----

@settings(max_examples=60, deadline=None)
@given(st.floats(0.05, 3.0), st.floats(0.01, 20.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0),
       st.floats(-1.0, 1.0))
def test_ray_sphere_towards_the_centre(radius, gap, x, y, z):
    direction = np.array([x, y, z])
    if np.linalg.norm(direction) < 1e-3:
        direction = np.array([1.0, 0.0, 0.0])
    direction /= np.linalg.norm(direction)
    offset = -(radius + gap) * direction  # origin outside, ray aimed at the centre
    size = np.array([radius, 0.0, 0.0])
    assert ray_sphere(offset, direction, size) == pytest.approx(gap, abs=1e-9)
    assert ray_sphere(offset, -direction, size) == np.inf  # sphere behind the origin
    inside = 0.5 * radius * direction  # from inside: where the ray leaves
    assert ray_sphere(inside, direction, size) == pytest.approx(0.5 * radius, abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.05, 2.0), min_size=3, max_size=3), st.integers(0, 2),
       st.sampled_from([-1.0, 1.0]), st.floats(0.0, 10.0))
def test_ray_box_along_an_axis(half_sizes, axis, sign, gap):
    size = np.asarray(half_sizes)
    point = np.zeros(3)
    point[axis] = -sign * (size[axis] + gap)
    vec = np.zeros(3)
    vec[axis] = sign
    assert ray_box(point, vec, size) == pytest.approx(gap, abs=1e-9)
    assert ray_box(np.zeros(3), vec, size) == pytest.approx(size[axis], abs=1e-12)  # inside
    beside = point.copy()
    beside[(axis + 1) % 3] = 1.01 * size[(axis + 1) % 3]  # parallel, outside the slab
    assert ray_box(beside, vec, size) == np.inf


# ----- models the caster refuses -----

def test_unsupported_geom_types_are_refused():
    model = mujoco.MjModel.from_xml_string("""
    <mujoco><asset><material name="grey"/></asset><worldbody>
      <geom type="cylinder" size="0.2 1"/><geom type="box" size="1 1 1" pos="3 0 0"/>
    </worldbody></mujoco>""")
    assert unsupported_geom_types(model, -1) == ["mjGEOM_CYLINDER"]
    with pytest.raises(UnsupportedGeomError, match="mjGEOM_CYLINDER"):
        build_ray_scene(model, _forward(model), -1, MAX_RANGE_M)
    assert issubclass(UnsupportedGeomError, ValueError)


def test_moving_geoms_and_bad_arguments_are_refused(hand_made):
    model, data, drone = hand_made
    with pytest.raises(RayModelError, match="welded"):
        build_ray_scene(model, data, -1, MAX_RANGE_M)  # the drone's sphere would be hittable
    with pytest.raises(RayModelError, match="max_range_m"):
        build_ray_scene(model, data, drone, 0.0)
    with pytest.raises(RayModelError, match="max_candidates"):
        build_ray_scene(model, data, drone, MAX_RANGE_M, 0)


# ----- the MJX environment uses it -----

def test_env_cast_depths_use_the_culled_caster():
    from mjquad.backends.mjx import MjxQuadEnv

    env = MjxQuadEnv(["forest_0"])
    assert env.depth_caster == "mjx_rays"
    model, _, drone, directions_body, world = shipped("forest")
    rng = np.random.default_rng(7)
    positions = rng.uniform(world.scene.flight_bounds_lo, world.scene.flight_bounds_hi,
                            (8, 3)).astype(np.float32)
    quaternions = Rotation.random(8, random_state=8).as_quat(scalar_first=True)
    quaternions = quaternions.astype(np.float32)
    depths, counts = jax.jit(jax.vmap(env.cast_depths_counted))(positions, quaternions)
    rotations = Rotation.from_quat(np.float64(quaternions), scalar_first=True).as_matrix()
    directions = np.einsum("nij,rj->nri", rotations, directions_body).astype(np.float32)
    reference = StaticRayCaster(model, drone, MAX_RANGE_M).cast(positions, directions)
    assert_same_depths(depths, reference, 2e-4)  # the env turns directions in float32 itself
    np.testing.assert_array_equal(np.asarray(counts["depth_geoms_culled"]), 0.0)
    assert np.all(np.asarray(counts["depth_geoms_in_range"]) >= 1.0)  # the floor at least
