"""The compiled fast paths of the procedural worlds on the CPU (MjQuad-ForestRandom-v0's
trunks, MjQuad-MixedRandom's capsules, boxes and ceilings) give the NumPy references' numbers,
and a missing library fails loudly.

- mjquad.backends.procedural_rays (trunk_rays.c, obstacle_rays.c) against
  mjquad.backends.trunk_rays / obstacle_rays (NumPy): bit for bit on the same world directions
  (the brief's bound was 1e-5 m), on random worlds and rays from anywhere in and around them
  (below the ground, inside obstacles, above the tops, straight up and down, NaN origins); with
  body-frame directions turned in C, within 1e-12 m (measured 1.4e-14 m: the rotation sums its
  three products in another order than np.einsum).
- mjquad.task.procedural_sight (trunk_sight.c, obstacle_sight.c) against trunks_sdf /
  obstacles_sdf and mjquad.track.geometry.furthest_visible_point: bit for bit, NaN viewers
  included.
- the CPU vector env over 16 procedural forests and 8 mixed worlds: a rollout with the compiled
  paths equals the same rollout on the NumPy references to 1e-9 (the depths' last digits).
- a missing library raises an error naming the library file pattern and folder, unless the
  caller asked for the NumPy path (compiled=False).
"""

import numpy as np
import pytest

import mjquad.backends.mujoco_cpu as mujoco_cpu
import mjquad.sdf.compiled as sdf_compiled
import mjquad.sdf.grid as grid
from mjquad.backends.cpu_library import CpuLibraryError, cpu_library
from mjquad.backends.obstacle_rays import cast_obstacle_rays
from mjquad.backends.procedural_rays import ObstacleRayCaster, TrunkRayCaster
from mjquad.backends.trunk_rays import cast_trunk_rays
from mjquad.sdf.compiled import SdfLibraryError
from mjquad.task.procedural_sight import obstacles_sdf_compiled, trunks_sdf_compiled
from mjquad.world.forest_random import random_forest_world
from mjquad.task.mixed_obstacles import TrackObstacles, obstacle_set, obstacles_sdf
from mjquad.world.mixed_random import random_mixed_world
from mjquad.task.obstacles import trunk_set, trunks_sdf
from mjquad.task.tracks import track_path
from mjquad.track.geometry import point_at_arclength
from mjquad.task.observation import rotation_matrix_from_quaternion
from mjquad.task.step import _guidance


def random_trunks(rng, num_tracks=6, max_trunks=40, height_m=8.0):
    counts = rng.integers(1, max_trunks + 1, num_tracks)
    xy = [rng.uniform([-15, -8], [15, 8], size=(n, 2)) for n in counts]
    radius = [rng.uniform(0.05, 0.6, n) for n in counts]
    return trunk_set(xy, radius, height_m, max_trunks)


def random_origins(rng, trunks, num_envs):
    track_id = rng.integers(0, trunks.radius_m.shape[0], num_envs)
    origins = np.stack([rng.uniform(-18, 18, num_envs), rng.uniform(-10, 10, num_envs),
                        rng.uniform(-0.5, 9.5, num_envs)], axis=-1)
    # Some on a trunk's surface region or inside one.
    inside = rng.random(num_envs) < 0.2
    pick = rng.integers(0, 1, num_envs)
    origins[inside, :2] = trunks.xy_m[track_id[inside], pick[inside]] + rng.normal(
        0.0, 0.2, (inside.sum(), 2))
    return track_id, origins


def random_directions(rng, num_envs, num_rays):
    directions = rng.normal(size=(num_envs, num_rays, 3))
    directions[:, :4] = [[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0]]  # along the axes
    return directions / np.linalg.norm(directions, axis=-1, keepdims=True)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_trunk_rays_equal_the_numpy_reference(seed):
    rng = np.random.default_rng(seed)
    trunks = random_trunks(rng)
    track_id, origins = random_origins(rng, trunks, 300)
    directions = random_directions(rng, 300, 144)
    want, _, _ = cast_trunk_rays(trunks, track_id, origins, directions, 10.0)
    got = TrunkRayCaster(trunks, 10.0, nthread=2).cast(track_id, origins, directions)
    hits = want > 0
    assert 0.2 < hits.mean() < 0.9  # trunks, ground and misses all occur
    assert np.max(np.abs(got - want)) < 1e-5  # the brief's bound; in fact:
    np.testing.assert_array_equal(got, want)


def test_compiled_trunk_rays_with_body_directions():
    rng = np.random.default_rng(3)
    trunks = random_trunks(rng)
    track_id, origins = random_origins(rng, trunks, 200)
    quaternion = rng.normal(size=(200, 4))
    rotation = rotation_matrix_from_quaternion(quaternion / np.linalg.norm(quaternion, axis=-1,
                                                                           keepdims=True))
    body = random_directions(rng, 1, 144)[0]
    want, _, _ = cast_trunk_rays(trunks, track_id, origins,
                                 np.einsum("nij,rj->nri", rotation, body), 10.0)
    got = TrunkRayCaster(trunks, 10.0, nthread=1).cast_body(track_id, origins, rotation, body)
    np.testing.assert_array_equal(got < 0, want < 0)
    assert np.max(np.abs(got - want)) < 1e-12


def test_compiled_trunk_rays_refuse_bad_track_ids():
    trunks = random_trunks(np.random.default_rng(4), num_tracks=2)
    caster = TrunkRayCaster(trunks, 10.0)
    with pytest.raises(ValueError, match=r"track_id must be 1 ids in \[0, 2\)"):
        caster.cast(np.array([2]), np.zeros((1, 3)), np.ones((1, 3, 3)))


def test_compiled_trunk_sdf_equals_the_numpy_expression():
    rng = np.random.default_rng(5)
    trunks = random_trunks(rng)
    track_id, origins = random_origins(rng, trunks, 100)
    points = origins[:, None, :] + rng.normal(0.0, 2.0, (100, 9, 3))
    points[0, 0] = np.nan
    got = trunks_sdf_compiled(trunks, track_id, points)
    want = trunks_sdf(trunks, track_id, points)
    np.testing.assert_array_equal(got, want)
    assert np.isnan(got[0, 0])


def random_obstacles(rng, num_tracks=5, capsules=20, boxes=12):
    tracks = []
    for track in range(num_tracks):
        c, b = rng.integers(1, capsules + 1), rng.integers(1, boxes + 1)
        start = rng.uniform([-15, -8, -1], [15, 8, 4], (c, 3))
        end = start + rng.normal(0.0, 3.0, (c, 3))
        end[0] = start[0]  # a sphere
        end[1] = start[1] + [0.0, 0.0, 5.0]  # upright
        tracks.append(TrackObstacles(start, end, rng.uniform(0.05, 0.8, c),
                                     rng.uniform([-15, -8, 0], [15, 8, 5], (b, 3)),
                                     rng.uniform(0.05, 2.5, (b, 3)), rng.uniform(-np.pi, np.pi, b),
                                     None if track % 2 else float(rng.uniform(4.0, 8.0))))
    return obstacle_set(tracks, capsules, boxes)


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_obstacle_rays_equal_the_numpy_reference(seed):
    rng = np.random.default_rng(20 + seed)
    obstacles = random_obstacles(rng)
    count = 300
    track_id = rng.integers(0, 5, count)
    origins = rng.uniform([-18, -10, -0.5], [18, 10, 9], (count, 3))
    origins[:40] = obstacles.box_centre_m[track_id[:40], 0]  # inside boxes
    origins[40:60] = obstacles.capsule_start_m[track_id[40:60], 1] + [0.0, 0.0, 2.0]  # capsules
    origins[60] = np.nan
    directions = random_directions(rng, count, 144)
    directions[:, 4] = [np.cos(0.3), np.sin(0.3), 0.0]  # along a yawed box's face, maybe
    want, _, _ = cast_obstacle_rays(obstacles, track_id, origins, directions, 10.0)
    got = ObstacleRayCaster(obstacles, 10.0, nthread=2).cast(track_id, origins, directions)
    assert 0.3 < (want > 0).mean() < 0.95
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(got[60], -1.0)


def test_compiled_obstacle_sdf_equals_the_numpy_expression():
    rng = np.random.default_rng(30)
    obstacles = random_obstacles(rng)
    track_id = rng.integers(0, 5, 200)
    points = rng.uniform([-18, -10, -1], [18, 10, 9], (200, 11, 3))
    points[0, 0] = np.nan
    got = obstacles_sdf_compiled(obstacles, track_id, points)
    np.testing.assert_array_equal(got, obstacles_sdf(obstacles, track_id, points))
    assert np.isnan(got[0, 0]) and (got < 0).mean() > 0.05  # inside some obstacles


@pytest.mark.parametrize("family", ["forest", "mixed"])
def test_compiled_visible_point_equals_the_numpy_search(family):
    world = random_forest_world(16) if family == "forest" else random_mixed_world(8)
    context, config = world.context, world.config
    rng = np.random.default_rng(6)
    count = 1500
    track_id = rng.integers(0, world.bank.num_tracks, count)
    # Along and around each track's guiding path, where the search matters.
    arclength_m = rng.uniform(0.0, 1.0, count) * world.bank.path_length_m[track_id]
    on_path = point_at_arclength(track_path(world.bank, track_id), arclength_m)
    position_m = on_path + rng.normal(0.0, [1.5, 1.5, 0.7], (count, 3))
    position_m[:3] = np.nan
    velocity_mps = np.zeros((count, 3))
    next_waypoint = np.zeros(count, dtype=np.int32)
    blocked = 0
    for nthread in (1, 2):
        fast = _guidance(config, context, track_id, next_waypoint, position_m, velocity_mps,
                         arclength_m, np, nthread, compiled=True)
        plain = _guidance(config, context, track_id, next_waypoint, position_m, velocity_mps,
                          arclength_m, np, nthread, compiled=False)
        for ours, theirs in zip(fast, plain):
            np.testing.assert_array_equal(ours, theirs)
        ahead = np.linalg.norm(fast[2] - position_m, axis=-1)
        blocked = np.sum(ahead < 0.9 * config.visible_point_max_ahead_m)
    assert blocked > 100  # many lines of sight end at an obstacle before the look-ahead


@pytest.mark.parametrize("family", ["forest", "mixed"])
def test_procedural_rollout_equals_the_numpy_references(monkeypatch, family):
    world = random_forest_world(16) if family == "forest" else random_mixed_world(8)
    reference = cast_trunk_rays if family == "forest" else cast_obstacle_rays

    def rollout(num_envs=48, steps=150):
        env = mujoco_cpu.MjQuadVectorEnv([], num_envs, nthread=2, world=world)
        records, rng = [], np.random.default_rng(7)
        observations, _ = env.reset(seed=11)
        records.append(observations)
        platform = world.platform
        hover = 2.0 * platform.hover_thrust_n / platform.collective_thrust_max_n - 1.0
        for _ in range(steps):
            actions = np.clip(rng.normal(0.0, 0.5, (num_envs, 4)) + [hover, 0, 0, 0], -1, 1)
            observations, rewards, terminated, truncated, infos = env.step(actions)
            records += [observations, rewards, terminated, truncated,
                        env.runner.depths_m.copy()]
        return records

    fast = rollout()

    class NumpyRays:
        def cast_body(self, track_id, origins, rotation, body):
            directions = np.einsum("nij,rj->nri", rotation, body)
            return reference(world.context.trunks, track_id, origins, directions,
                             world.config.depth_max_range_m)[0]

    init = mujoco_cpu.CpuTaskRunner.__init__

    def numpy_runner(self, *args, **kwargs):
        init(self, *args, **kwargs)
        self.obstacle_rays = NumpyRays()

    task_step, begin = mujoco_cpu.task_step, mujoco_cpu.begin_episodes
    monkeypatch.setattr(mujoco_cpu.CpuTaskRunner, "__init__", numpy_runner)
    monkeypatch.setattr(mujoco_cpu, "task_step",
                        lambda *a, **k: task_step(*a, **dict(k, compiled=False)))
    monkeypatch.setattr(mujoco_cpu, "begin_episodes",
                        lambda *a, **k: begin(*a, **dict(k, compiled=False)))
    plain = rollout()
    assert sum(int(np.sum(r)) for r in fast[3::5]) > 5  # episodes ended and were reset
    for index, (ours, theirs) in enumerate(zip(fast, plain)):
        # Depths differ in the last digits (the directions' rotation); everything else matches
        # to the depths' rounding.
        np.testing.assert_allclose(ours, theirs, rtol=1e-9, atol=1e-9, err_msg=f"record {index}")


def test_a_missing_cpu_library_names_the_file(tmp_path):
    with pytest.raises(CpuLibraryError, match=r"no libmjquad_cpu\*\.so in " + str(tmp_path)):
        cpu_library(search_dir=tmp_path)
    assert cpu_library() is not None


def test_a_missing_sdf_library_names_the_file(tmp_path, monkeypatch):
    monkeypatch.setattr(sdf_compiled, "_LIBRARY_DIR", tmp_path)
    monkeypatch.setattr(sdf_compiled, "_library", None)
    monkeypatch.setattr(sdf_compiled, "_functions", {})
    monkeypatch.setattr(grid, "_trilinear_function", None)
    values = np.zeros((3, 3, 3), np.float32)
    points = np.zeros((2, 3))
    with pytest.raises(SdfLibraryError, match=r"no libmjquad_sdf\*\.so in " + str(tmp_path)):
        grid.sdf_value(values, np.zeros(3), 1.0, points)
    trunks = random_trunks(np.random.default_rng(8), num_tracks=1)
    with pytest.raises(SdfLibraryError, match="libmjquad_sdf"):
        trunks_sdf_compiled(trunks, np.zeros(1, np.int64), points[None])
    # Asked for explicitly, the NumPy expression needs no library.
    np.testing.assert_array_equal(grid.sdf_value(values, np.zeros(3), 1.0, points, compiled=False),
                                  [0.0, 0.0])
