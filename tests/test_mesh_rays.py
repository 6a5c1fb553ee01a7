"""The JAX mesh ray caster (mjquad.backends.mesh_rays) against MuJoCo's mj_ray on a small mesh
world: the OBJ hall of tests/user_world.py (a floor quad, three 16-sided columns, a roof slab)
plus a primitive box, which the analytic caster (mjquad.backends.mjx_rays) handles."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import mjquad  # noqa: F401  (loads the CTBR plugin)
from mjquad.backends.mesh_rays import (
    MESH,
    build_mesh_ray_scene,
    cast_mesh_rays,
    merge_casts,
    mesh_triangles,
    ray_triangles,
)
from mjquad.backends.mjx_rays import build_ray_scene, cast_rays, unsupported_geom_types
from mjquad.backends.static_rays import RayModelError, StaticRayCaster
from mjquad.scene.triangle_grid import cluster_triangles
from mjquad.quad.depth import ray_directions_body
from user_world import COLUMN_RADIUS_M, COLUMNS_XY, HALL_HEIGHT_M, hall_meshes

MAX_RANGE_M = 10.0
PARITY_TOLERANCE_M = 0.01  # the bound; measured below 1e-4 m (see the tests)


def _numbers(array) -> str:
    return " ".join(f"{value:.6f}" if isinstance(value, float) else str(value)
                    for value in np.asarray(array).ravel().tolist())


def hall_xml() -> str:
    meshes = hall_meshes(roof=True)
    assets = "".join(f'<mesh name="{name}" inertia="shell" vertex="{_numbers(mesh.vertices * 1.0)}"'
                     f' face="{_numbers(mesh.faces)}"/>' for name, mesh in meshes.items())
    geoms = "".join(f'<geom type="mesh" mesh="{name}" contype="0" conaffinity="0"/>'
                    for name in meshes)
    return f"""
    <mujoco><asset><material name="grey"/>{assets}</asset><worldbody>
      {geoms}
      <geom name="crate" type="box" size="0.3 0.3 0.3" pos="3 -2 1" euler="0 0 30"
            contype="0" conaffinity="0"/>
      <body name="drone" pos="0 0 1.5"><freejoint/><geom type="sphere" size="0.1"/></body>
    </worldbody></mujoco>"""


@pytest.fixture(scope="module")
def hall():
    model = mujoco.MjModel.from_xml_string(hall_xml())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    drone = model.body("drone").id
    return model, data, drone


def body_directions():
    """The observation's 144 ray directions (body frame, (144, 3))."""
    return np.asarray(ray_directions_body(), np.float64)


def poses(count, seed):
    """float32 origins (N, 3) inside the hall and world directions (N, 144, 3) of random
    attitudes, as float32 values."""
    rng = np.random.default_rng(seed)
    origins = rng.uniform((-0.5, -2.5, 0.2), (8.5, 2.5, 2.8), (count, 3)).astype(np.float32)
    rotations = Rotation.random(count, random_state=seed).as_matrix()
    directions = np.einsum("nij,rj->nri", rotations, body_directions()).astype(np.float32)
    return origins, directions


def reference(model, drone, origins, directions):
    return StaticRayCaster(model, drone, MAX_RANGE_M).cast(origins, directions)


def jax_depths(model, data, drone, origins, directions, num_candidates=64, ray_candidates=8):
    mesh = build_mesh_ray_scene(model, data, drone, MAX_RANGE_M, num_candidates, ray_candidates)
    primitives = build_ray_scene(model, data, drone, MAX_RANGE_M, skip_types=(MESH,))

    def cast(origin, direction):
        return merge_casts(cast_rays(primitives, origin, direction),
                           cast_mesh_rays(mesh, origin, direction))

    return jax.jit(jax.vmap(cast))(origins, directions)


def test_triangles_and_clusters_cover_the_meshes(hall):
    model, data, drone = hall
    geoms = np.flatnonzero(model.geom_type == MESH)
    triangles = mesh_triangles(model, data, geoms)
    assert triangles.shape == (int(model.mesh_facenum.sum()), 3, 3)
    # The compiled meshes are placed back where the OBJ had them.
    np.testing.assert_allclose(triangles[..., 2].min(), 0.0, atol=1e-9)
    np.testing.assert_allclose(triangles[..., 2].max(), HALL_HEIGHT_M + 0.2, atol=1e-9)
    clusters = cluster_triangles(triangles, cell_m=1.0, cluster_size=8)
    assert clusters.num_triangles == len(triangles)
    kept = clusters.vertices_m[clusters.valid]  # (T, 3, 3) in cluster order
    np.testing.assert_array_equal(np.sort(kept.reshape(len(kept), -1), axis=0),
                                  np.sort(triangles.reshape(len(triangles), -1), axis=0))
    corners = clusters.vertices_m.reshape(clusters.num_clusters, -1, 3)
    gap = np.linalg.norm(corners - clusters.center_m[:, None], axis=-1)
    assert np.all(gap[np.repeat(clusters.valid, 3, axis=1)] <=
                  np.repeat(clusters.radius_m[:, None], corners.shape[1], 1)[
                      np.repeat(clusters.valid, 3, axis=1)])
    # Large triangles share clusters only with their like: the floor's two (5.1 m from their
    # centroids to the farthest corner) and the slab's 12 (up to 3.9 m) go to 8 m cells, the
    # columns' 3 m tall sides (1.5 m) to 2 m cells, so no cluster mixes floor and columns.
    axes = np.asarray(COLUMNS_XY)  # (3, 2)
    near_axis = np.linalg.norm(clusters.vertices_m[..., None, :2] - axes, axis=-1).min(-1)
    column = np.all(near_axis <= COLUMN_RADIUS_M + 1e-6, axis=-1) & clusters.valid  # (C, S)
    big = clusters.radius_m > 4.0
    assert np.sum(clusters.valid[big]) >= 2 and not np.any(column[big])
    assert clusters.radius_m[column.any(axis=1)].max() < 2.0


def test_ray_triangles_edges_and_misses():
    triangle = jnp.asarray([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])  # (1, 3, 3)
    down = jnp.asarray([0.0, 0.0, -1.0])
    points = jnp.asarray([[0.2, 0.2, 2.0],     # inside
                          [0.5, 0.5, 2.0],     # on the hypotenuse
                          [0.0, 0.0, 2.0],     # on a corner
                          [0.5001, 0.5, 2.0],  # just past the hypotenuse
                          [0.2, 0.2, -1.0]])   # below: the triangle lies behind
    t = jax.jit(jax.vmap(lambda p: ray_triangles(p, down, triangle)))(points)[:, 0]
    np.testing.assert_allclose(np.asarray(t), [2.0, 2.0, 2.0, np.inf, np.inf])
    up = ray_triangles(jnp.asarray([0.2, 0.2, -1.0]), -down, triangle)  # two-sided
    np.testing.assert_allclose(np.asarray(up), [1.0])
    sideways = ray_triangles(jnp.asarray([-1.0, 0.2, 0.0]), jnp.asarray([1.0, 0.0, 0.0]),
                             triangle)  # in the triangle's plane: parallel, a miss
    assert np.asarray(sideways)[0] == np.inf


def test_hall_matches_mj_ray_float32(hall):
    model, data, drone = hall
    origins, directions = poses(24, seed=3)
    cast = jax_depths(model, data, drone, origins, directions)
    expected = reference(model, drone, origins, directions)
    depths = np.asarray(cast.distance_m, np.float64)
    np.testing.assert_array_equal(depths < 0, expected < 0, err_msg="hit / miss differ")
    error = np.abs(depths - expected).max()
    print(f"max |mesh_rays - mj_ray| = {error:.2e} m over {expected.size} rays")
    assert error < 1e-4  # measured 1.4e-6 m; the issue asks for 1 cm
    assert np.any(expected < 0) and np.any(expected > 0)  # both misses and hits were cast
    np.testing.assert_array_equal(np.asarray(cast.culled_in_range), 0)


def test_rays_grazing_column_edges_match_mj_ray(hall):
    """Rays passing 1 mm inside and outside a column's silhouette and its top rim."""
    model, data, drone = hall
    x, y = COLUMNS_XY[0]
    # A 16-sided column: its vertices lie on the radius, its flat sides at r cos(pi / 16).
    apothem = COLUMN_RADIUS_M * np.cos(np.pi / 16)
    offsets = np.array([-0.001, 0.001, apothem - 0.001, apothem + 0.001,
                        COLUMN_RADIUS_M - 0.001, COLUMN_RADIUS_M + 0.001])
    origin = np.array([x - 3.0, y, 1.0])
    targets = np.stack([np.full(6, x), y + offsets, np.full(6, 1.0)], -1)  # (6, 3)
    # Off the plane y = y_axis: that plane holds a vertical edge of the column, and rays along
    # an edge shared by two triangles may pass between both in mj_ray (float64 rounding).
    rim = np.array([[x, y, HALL_HEIGHT_M - 0.001], [x, y, HALL_HEIGHT_M + 0.001]])
    targets = np.concatenate([targets, rim + [COLUMN_RADIUS_M * 0.5, 0.05, 0.0]])
    rays = targets - origin
    rays /= np.linalg.norm(rays, axis=-1, keepdims=True)
    origins = origin[None].astype(np.float32)
    directions = rays[None].astype(np.float32)
    cast = jax_depths(model, data, drone, origins, directions)
    expected = reference(model, drone, origins, directions)
    depths = np.asarray(cast.distance_m, np.float64)
    np.testing.assert_array_equal(depths < 0, expected < 0)
    np.testing.assert_allclose(depths, expected, rtol=0, atol=PARITY_TOLERANCE_M)
    hits_column = (expected[0] > 0) & (expected[0] < 3.0)
    assert hits_column[[0, 1, 2]].all() and not hits_column[5]  # through the axis; 1 mm past r


def test_culling_counts_what_it_drops(hall):
    """Where the counter reads 0 the culled cast equals the one without culling; culling only
    ever loses hits (reads farther or -1), never brings one nearer."""
    model, data, drone = hall
    origins, directions = poses(8, seed=5)
    exact = jax_depths(model, data, drone, origins, directions, None, None)
    np.testing.assert_array_equal(np.asarray(exact.culled_in_range), 0)
    near = np.where(np.asarray(exact.distance_m) < 0, np.inf, np.asarray(exact.distance_m))
    for stage_1, stage_2 in ((12, None), (None, 1), (12, 2)):
        culled = jax_depths(model, data, drone, origins, directions, stage_1, stage_2)
        np.testing.assert_array_equal(np.asarray(culled.in_range), np.asarray(exact.in_range))
        complete = np.asarray(culled.culled_in_range) == 0
        assert 0 < complete.sum() < len(complete), (stage_1, stage_2)
        np.testing.assert_allclose(np.asarray(culled.distance_m)[complete],
                                   np.asarray(exact.distance_m)[complete], rtol=0, atol=1e-5)
        far = np.where(np.asarray(culled.distance_m) < 0, np.inf, np.asarray(culled.distance_m))
        assert np.all(far >= near - 1e-5)
    tight = jax_depths(model, data, drone, origins, directions, 1, 1)
    far = np.where(np.asarray(tight.distance_m) < 0, np.inf, np.asarray(tight.distance_m))
    assert np.all(np.asarray(tight.culled_in_range) >= 1) and np.any(far > near + 0.1)


def test_scenes_without_meshes_are_refused():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><asset><material name="grey"/></asset><worldbody>'
        '<geom type="box" size="1 1 1"/></worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with pytest.raises(RayModelError, match="no hittable mesh"):
        build_mesh_ray_scene(model, data, -1, MAX_RANGE_M)


def test_mesh_types_are_left_to_the_mesh_caster(hall):
    model, _, drone = hall
    assert unsupported_geom_types(model, drone) == ["mjGEOM_MESH"]
    assert unsupported_geom_types(model, drone, skip_types=(MESH,)) == []


# ----- the MJX environment uses it -----

HALL_TRACK = """\
scene: hall
train: true
clearance_m: 0.2
start:
  position: [0.0, 0.0, 1.5]
waypoints:
  - position: [3.0, 0.0, 1.5]
    yaw_deg: 0
    tolerance: 0.6
  - position: [7.5, 0.0, 1.5]
    direction: [1, 0, 0]
    tolerance: 0.6
"""


def test_env_on_an_imported_mesh_world_casts_mesh_rays(tmp_path, monkeypatch):
    from mjquad.backends.mjx import MjxQuadEnv
    from mjquad.cli import main as mjquad_main
    from user_world import write_hall

    monkeypatch.setenv("MJQUAD_USER_DIR", str(tmp_path / "user"))
    write_hall(tmp_path / "hall.obj")
    assert mjquad_main(["scene", "import", str(tmp_path / "hall.obj"), "--resolution", "0.2"]) == 0
    (tmp_path / "user" / "tracks").mkdir()
    (tmp_path / "user" / "tracks" / "hall_0.yaml").write_text(HALL_TRACK)
    assert mjquad_main(["track", "plan", "hall_0"]) == 0
    env = MjxQuadEnv(["hall_0"])
    assert env.depth_caster == "mjx_rays+mesh_rays"
    origins, _ = poses(6, seed=11)
    quaternions = Rotation.random(6, random_state=12).as_quat(scalar_first=True)
    quaternions = quaternions.astype(np.float32)
    depths, counts = jax.jit(jax.vmap(env.cast_depths_counted))(origins, quaternions)
    rotations = Rotation.from_quat(np.float64(quaternions), scalar_first=True).as_matrix()
    directions = np.einsum("nij,rj->nri", rotations,
                           np.asarray(env.world.context.ray_directions_body))
    expected = StaticRayCaster(env.model, env.index.body_id, env.config.depth_max_range_m).cast(
        origins, directions.astype(np.float32))
    depths = np.asarray(depths, np.float64)
    np.testing.assert_array_equal(depths < 0, expected < 0)
    # The env turns the directions in float32 itself: 2e-4 m as for the primitive scenes.
    np.testing.assert_allclose(depths, expected, rtol=0, atol=2e-4)
    np.testing.assert_array_equal(np.asarray(counts["depth_geoms_culled"]), 0.0)
    assert np.all(np.asarray(counts["depth_geoms_in_range"]) >= 1.0)
