"""Procedural forests (MjQuad-ForestRandom-v0): generation, exact trunk SDF and rays, both
backends, the held-out evaluation.

What is tested and why:
- generation (mjquad.scene.random_forest): a seed fixes a variant exactly; the track keeps its
  promised clearances (waypoints and start >= collision radius + waypoint_margin_m from every
  trunk surface, every guiding-path segment >= radius + planner_min_margin_m from the exact
  SDF, sampled every 5 cm),
  the waypoints lie on the path, counts stay within the distribution's ranges;
- the planner's 2.5-D grid (planning_sdf) equals the exact 3-D bake of the same primitives at
  every voxel at and above the ground, where the planner searches;
- mjquad.task.obstacles.trunks_sdf (what the task uses for collisions and visibility) equals the
  analytic primitive union of the variant, padding trunks change nothing, and jax.numpy float32
  agrees with NumPy float64;
- mjquad.backends.trunk_rays (the depth rays of both backends) against mujoco.mj_ray on the
  variant's MJCF scene (exact in float64) and JAX float32 with culling against NumPy;
- the culling bound TRUNK_CANDIDATES holds with margin on 64 variants (so the MJX depth misses
  no trunk);
- the CPU env over a bank of variants: fixed (1-row, never written) checkpoint store, pinned
  tracks; pick_enabled with per-environment masks;
- CPU (float64) vs MJX (float32) on one scripted flight through a forest (passes a waypoint,
  then hits a trunk): the full open-loop replay (observations, reward terms, terminations, with
  the tolerances of tests/parity.py) is marked slow (~19 s, compiling the MJX
  step); its fast cousin compares the MJX reset and MJX depths cast at every state the CPU
  flight visited;
- evaluate_unseen_forests / markdown_rows / trained_speed_limit.

Measured values quoted beside the tolerances are the worst cases on the seeds used here (for
the parity flight, above PARITY_SEEDS).
"""

import csv
import dataclasses

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import mjquad  # noqa: F401  (loads the CTBR plugin)
from parity import assert_observations_agree, assert_steps_agree, fly_through_first_waypoint, \
    replay_on_mjx
from scripted_flight import velocity_action
from mjquad.backends.mjx import TRUNK_CANDIDATES, MjxQuadEnv
from mjquad.backends.mjx import make_env as make_mjx_env
from mjquad.backends.mjx_rays import BOUND_MARGIN_M
from mjquad.backends.mujoco_cpu import MjQuadEnv
from mjquad.backends.trunk_rays import cast_trunk_rays
from mjquad.backends.mujoco_cpu import make_env as make_cpu_env
from mjquad.backends.mujoco_cpu import make_vector_env as make_cpu_vector_env
from mjquad.envs import env_ids, get_spec
from mjquad.evaluation.generalize import (
    GeneralizationRow,
    _row,
    evaluate_unseen_forests,
    markdown_rows,
    trained_speed_limit,
    write_generalization,
)
from mjquad.evaluation.pilots import PolicyPilot
from mjquad.evaluation.rollout import OUTCOMES
from mjquad.policy import Policy
from mjquad.quad.depth import ray_directions_body
from mjquad.quad.model import DepthCameraConfig
from mjquad.quad.params import load_platform
from mjquad.scene.random_forest import (
    ForestDistribution,
    planning_sdf,
    sample_forest_variant,
    sample_forest_variants,
    variant_primitives,
    variant_scene,
)
from mjquad.sdf.bake import BakeParams, bake_primitives
from mjquad.task.checkpoints import pick_enabled
from mjquad.task.config import TaskConfig, default_task_config
from mjquad.world.forest_random import HELD_OUT_FIRST_SEED, variants_world
from mjquad.task.obstacles import PADDING_XY_M, trunk_set, trunk_set_as, trunks_sdf

DIST = ForestDistribution()
MAX_RANGE_M = 10.0
PLATFORM = load_platform()
BANK_SEEDS = range(64)


@pytest.fixture(scope="module")
def bank():
    """The variants of seeds 0..63, drawn over a 2-process pool (~6 s)."""
    return sample_forest_variants(BANK_SEEDS, processes=2)


# ----- generation -----

def _same_variant(a, b) -> bool:
    ta, tb = a.track, b.track
    return (np.array_equal(a.trunk_xy_m, b.trunk_xy_m)
            and np.array_equal(a.trunk_radius_m, b.trunk_radius_m)
            and np.array_equal(ta.start_position, tb.start_position)
            and ta.start_yaw_rad == tb.start_yaw_rad
            and np.array_equal(ta.waypoint_positions, tb.waypoint_positions)
            and np.array_equal(ta.waypoint_directions, tb.waypoint_directions)
            and np.array_equal(ta.guiding_path, tb.guiding_path))


def test_a_seed_fixes_its_variant_exactly(bank):
    # In-process draws equal the pool's (another process): nothing depends on global state.
    for seed in (0, 17, 63):
        again = sample_forest_variant(seed)
        assert again.seed == seed and again.track.name == f"forest_random_{seed}"
        assert _same_variant(again, bank[seed])
    # Different seeds: different trunks and different tracks (all 64 pairwise).
    starts = np.array([v.track.start_position for v in bank])
    assert len(np.unique(starts, axis=0)) == len(bank)
    first_trunk = np.array([v.trunk_xy_m[0] for v in bank])
    assert len(np.unique(first_trunk, axis=0)) == len(bank)


def _distance_to_polyline(points, path):
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("psi,si->ps", points[:, None, :] - a, ab) / np.sum(ab * ab, -1), 0, 1)
    nearest = a + t[..., None] * ab  # (P, S, 3)
    return np.linalg.norm(nearest - points[:, None, :], axis=-1).min(axis=-1)


def test_tracks_keep_their_clearances_and_ranges(bank):
    worst_waypoint_gap, worst_segment_sdf, worst_on_path = np.inf, np.inf, 0.0
    waypoint_counts, trunk_counts = [], []
    for variant in bank:
        track = variant.track
        points = np.vstack([track.start_position, track.waypoint_positions])
        gaps = (np.linalg.norm(variant.trunk_xy_m[:, None] - points[None, :, :2], axis=-1)
                - variant.trunk_radius_m[:, None])
        worst_waypoint_gap = min(worst_waypoint_gap, gaps.min())
        waypoint_counts.append(len(track.waypoint_positions))
        trunk_counts.append(len(variant.trunk_radius_m))

        path = track.guiding_path
        np.testing.assert_array_equal(path[0], track.start_position)
        assert np.all(path >= DIST.bounds_lo) and np.all(path <= DIST.bounds_hi), variant.seed
        exact = variant_primitives(variant.trunk_xy_m, variant.trunk_radius_m, DIST)
        for a, b in zip(path[:-1], path[1:]):
            samples = int(np.ceil(np.linalg.norm(b - a) / 0.05)) + 1
            along = a + np.linspace(0.0, 1.0, samples)[:, None] * (b - a)
            worst_segment_sdf = min(worst_segment_sdf, exact.sdf(along).min())
        worst_on_path = max(worst_on_path,
                            _distance_to_polyline(track.waypoint_positions, path).max())
        np.testing.assert_allclose(np.linalg.norm(track.waypoint_directions, axis=-1), 1.0,
                                   atol=1e-12)
    radius = PLATFORM.collision_radius_m
    assert worst_waypoint_gap >= radius + DIST.waypoint_margin_m  # measured 1.0026 (removal rule)
    # Measured 0.408 over the 64 variants; the planner's own check runs on its 0.2 m grid, so
    # allow 1 cm below the promised 0.35 m for the exact SDF between its samples.
    assert worst_segment_sdf >= radius + DIST.planner_min_margin_m - 0.01
    assert worst_on_path < 1e-9  # measured 0: the waypoints are path vertices
    lo, hi = DIST.waypoint_count_range
    assert lo <= min(waypoint_counts) and max(waypoint_counts) <= hi
    assert len(set(waypoint_counts)) == hi - lo + 1  # 64 seeds draw every count 2..6
    assert max(trunk_counts) <= DIST.max_trunks == 52  # measured 49 (51 over seeds 0..1023)
    assert min(trunk_counts) >= 1  # measured 13


def test_planning_sdf_equals_the_exact_bake_above_ground(bank):
    params = BakeParams(resolution_m=0.2, padding_m=0.4)
    for variant in bank[:3]:
        grid = planning_sdf(variant.trunk_xy_m, variant.trunk_radius_m, DIST)
        exact = bake_primitives(variant_primitives(variant.trunk_xy_m, variant.trunk_radius_m,
                                                   DIST), DIST.bounds_lo, DIST.bounds_hi, params,
                                "reference")
        np.testing.assert_array_equal(grid.origin, exact.origin)
        assert grid.shape == exact.shape == (205, 85, 35)
        z = grid.origin[2] + grid.spacing_m * np.arange(grid.shape[2])
        above = z >= -1e-9  # z = -0.4, -0.2 are below the ground; voxel 2 is at z = 0
        assert above.sum() == grid.shape[2] - 2
        error = np.abs(grid.values[:, :, above] - exact.values[:, :, above]).max()
        assert error <= 1e-6  # measured 0 (both float32 of the same distances)


# ----- exact trunk SDF -----

@pytest.fixture(scope="module")
def four(bank):
    """Variants 0..3 and their TrunkSet padded to the distribution's max_trunks."""
    variants = bank[:4]
    trunks = trunk_set([v.trunk_xy_m for v in variants], [v.trunk_radius_m for v in variants],
                       DIST.trunk_height_m, DIST.max_trunks)
    return variants, trunks


# Points in and around the flight volume: below the ground, above the trunk tops (8 m, caps
# to 8.45 m), beyond the patch's sides.
coordinate = st.tuples(st.floats(-25.0, 25.0), st.floats(-13.0, 13.0), st.floats(-3.0, 12.0))


@settings(max_examples=40, deadline=None)
@given(track=st.integers(0, 3), points=st.lists(coordinate, min_size=1, max_size=64))
def test_trunks_sdf_equals_the_primitive_union(four, track, points):
    variants, trunks = four
    points = np.asarray(points, dtype=np.float64)
    exact = variant_primitives(variants[track].trunk_xy_m, variants[track].trunk_radius_m,
                               DIST).sdf(points)
    result = trunks_sdf(trunks, np.array([track]), points[None])[0]
    np.testing.assert_allclose(result, exact, rtol=0, atol=1e-9)  # measured 0


def test_trunks_sdf_padding_and_jax(four):
    variants, trunks = four
    rng = np.random.default_rng(0)
    points = rng.uniform([-25, -13, -3], [25, 13, 12], (4, 2000, 3))
    track_id = np.arange(4)
    padded = trunks_sdf(trunks, track_id, points)
    tight = trunk_set([v.trunk_xy_m for v in variants], [v.trunk_radius_m for v in variants],
                      DIST.trunk_height_m)
    wide = trunk_set([v.trunk_xy_m for v in variants], [v.trunk_radius_m for v in variants],
                     DIST.trunk_height_m, 200)
    assert tight.max_trunks == max(len(v.trunk_radius_m) for v in variants) < DIST.max_trunks
    assert np.all(wide.xy_m[:, -1] == PADDING_XY_M) and np.all(wide.radius_m[:, -1] == 0)
    np.testing.assert_array_equal(trunks_sdf(tight, track_id, points), padded)
    np.testing.assert_array_equal(trunks_sdf(wide, track_id, points), padded)
    # Each environment reads its own track: the rows differ (variants differ).
    assert np.abs(padded[0] - trunks_sdf(trunks, np.zeros(4, int), points)[1]).max() > 0.1

    on_jax = trunk_set_as(trunks, jnp)
    result = jax.jit(lambda p, t: trunks_sdf(on_jax, t, p, jnp))(
        jnp.asarray(points, jnp.float32), jnp.asarray(track_id))
    assert result.dtype == jnp.float32 and result.shape == (4, 2000)
    np.testing.assert_allclose(np.asarray(result), padded, rtol=0, atol=1e-5)  # measured 9e-7

    with pytest.raises(ValueError, match="max_trunks"):
        trunk_set([v.trunk_xy_m for v in variants], [v.trunk_radius_m for v in variants],
                  DIST.trunk_height_m, 10)


# ----- trunk rays -----

def _scene_model(variant):
    model = mujoco.MjModel.from_xml_string(variant_scene(variant).to_mjcf())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("seed", [4, 10])
def test_trunk_rays_equal_mj_ray_float64(bank, seed):
    variant = bank[seed]
    model, data = _scene_model(variant)
    capsules = np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_CAPSULE)
    assert len(capsules) == len(variant.trunk_radius_m)
    xy, radius = data.geom_xpos[capsules, :2], model.geom_size[capsules, 0]
    # The MJCF prints 6 significant digits: the model's trunks are the variant's to 5e-5 m.
    np.testing.assert_allclose(xy, variant.trunk_xy_m, rtol=0, atol=1e-4)  # measured 4.6e-5
    np.testing.assert_allclose(radius, variant.trunk_radius_m, rtol=0, atol=1e-6)  # 5e-7
    np.testing.assert_allclose(data.geom_xpos[capsules, 2], DIST.trunk_height_m / 2, atol=1e-12)
    # So the reference rays are cast against the model's own trunks.
    trunks = trunk_set([xy], [radius], DIST.trunk_height_m, DIST.max_trunks)

    rng = np.random.default_rng(seed)
    count = 200
    origins = rng.uniform(DIST.bounds_lo, DIST.bounds_hi, (count, 3))
    directions = rng.normal(size=(count, 1, 3))
    directions[: count // 2, 0, 2] *= 0.2  # half of them near horizontal: more trunk hits
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    result, in_range, culled = cast_trunk_rays(trunks, np.zeros(count, int), origins,
                                               directions, MAX_RANGE_M)
    assert result.dtype == np.float64 and np.all(culled == 0)

    geom = np.zeros(1, np.int32)
    reference, hit_geom = np.empty(count), np.empty(count, int)
    for n in range(count):
        reference[n] = mujoco.mj_ray(model, data, origins[n], directions[n, 0], None, 1, -1, geom)
        hit_geom[n] = geom[0]
    reference = np.where(reference > MAX_RANGE_M, -1.0, reference)
    # mj_ray's ground is the drawn rectangle |x| <= 25, |y| <= 13; the task's is unbounded:
    # leave out the rays whose ground hit within range lies outside the rectangle.
    to_ground = np.where(directions[:, 0, 2] < 0, -origins[:, 2] / directions[:, 0, 2], np.inf)
    ground_xy = origins[:, :2] + to_ground[:, None] * directions[:, 0, :2]
    outside = (to_ground <= MAX_RANGE_M) & np.any(
        np.abs(ground_xy) > [DIST.length_m / 2 + 5, DIST.width_m / 2 + 5], axis=-1)
    assert outside.sum() <= 10  # measured 1 and 1
    kept = ~outside
    hits = reference[kept] > 0
    trunk_hits = hits & (hit_geom[kept] > 0)
    # Both kinds of hit and misses: measured 57 / 36 trunk, 42 / 50 ground, 101 / 114 misses.
    assert trunk_hits.sum() >= 30 and (hits & (hit_geom[kept] == 0)).sum() >= 30
    assert (~hits).sum() >= 50
    np.testing.assert_array_equal(result[kept, 0] < 0, reference[kept] < 0)
    np.testing.assert_allclose(result[kept, 0], reference[kept], rtol=0, atol=1e-9)  # 4e-14


def test_trunk_rays_jax_float32_with_culling_match_numpy(four):
    _, trunks = four
    config = default_task_config()
    body = ray_directions_body(DepthCameraConfig(fovy_deg=config.depth_fov_deg,
                                                 pitch_deg=config.depth_pitch_deg,
                                                 max_range_m=config.depth_max_range_m))
    rng = np.random.default_rng(1)
    count = 256
    origins = rng.uniform(DIST.bounds_lo, DIST.bounds_hi, (count, 3)).astype(np.float32)
    rotations = Rotation.random(count, random_state=3).as_matrix()
    directions = np.einsum("nij,rj->nri", rotations, body).astype(np.float32)
    track_id = rng.integers(0, 4, count)
    # Reference from the float32-rounded rays, so only the float32 arithmetic differs.
    reference, in_range, _ = cast_trunk_rays(trunks, track_id, origins.astype(np.float64),
                                             directions.astype(np.float64), MAX_RANGE_M)
    on_jax = trunk_set_as(trunks, jnp)
    distance, jax_in_range, culled = jax.jit(
        lambda o, v, t: cast_trunk_rays(on_jax, t, o, v, MAX_RANGE_M, jnp, TRUNK_CANDIDATES))(
        jnp.asarray(origins), jnp.asarray(directions), jnp.asarray(track_id))
    distance = np.asarray(distance)
    assert distance.dtype == np.float32 and distance.shape == (count, body.shape[0])
    assert TRUNK_CANDIDATES < DIST.max_trunks  # the culled path (top_k) is the one tested
    np.testing.assert_array_equal(np.asarray(jax_in_range), in_range)
    assert int(np.max(culled)) == 0
    assert 0.2 < np.mean(reference > 0) < 0.9  # measured 0.41: hits and misses
    np.testing.assert_array_equal(distance < 0, reference < 0)
    np.testing.assert_allclose(distance, reference, rtol=0, atol=1e-3)  # measured 1.1e-5


def test_culling_bound_holds_on_64_variants(bank):
    """Trunks within ray range (horizontal surface distance - BOUND_MARGIN_M <= 10 m, the
    culling's own criterion) of 2000 uniform points per variant: at most TRUNK_CANDIDATES."""
    rng = np.random.default_rng(5)
    worst = 0
    for variant in bank:
        points = rng.uniform(DIST.bounds_lo[:2], DIST.bounds_hi[:2], (2000, 2))
        gap = (np.linalg.norm(points[:, None] - variant.trunk_xy_m[None], axis=-1)
               - variant.trunk_radius_m - BOUND_MARGIN_M)
        worst = max(worst, int((gap <= MAX_RANGE_M).sum(axis=-1).max()))
    # Measured 28 here (and 30 over seeds 0..1023 on a 0.25 m grid: seed 598).
    assert 20 <= worst <= TRUNK_CANDIDATES == 32


# ----- task pieces -----

def test_pick_enabled_per_environment_masks():
    rng = np.random.default_rng(0)
    num_envs, num_tracks = 50, 7
    only = rng.integers(0, num_tracks, num_envs)
    masks = only[:, None] == np.arange(num_tracks)
    uniform = rng.random(num_envs)
    np.testing.assert_array_equal(pick_enabled(masks, uniform), only)
    np.testing.assert_array_equal(np.asarray(pick_enabled(jnp.asarray(masks),
                                                          jnp.asarray(uniform), jnp)), only)
    # Several True per row: the k-th True of each row, k = floor(u * count).
    masks = rng.random((num_envs, num_tracks)) < 0.5
    masks[:, 3] = True
    expected = [np.flatnonzero(row)[int(u * row.sum())] for row, u in zip(masks, uniform)]
    np.testing.assert_array_equal(pick_enabled(masks, uniform), expected)
    # (T,): one mask for every environment, as before.
    mask = np.array([False, True, True, False, True, False, False])
    expected = np.flatnonzero(mask)[np.floor(uniform * 3).astype(int)]
    result = pick_enabled(mask, uniform)
    assert result.dtype == np.int32
    np.testing.assert_array_equal(result, expected)
    np.testing.assert_array_equal(pick_enabled(mask, np.array([0.0, 0.999999, 0.5])), [1, 4, 2])


# ----- CPU environments -----

SPEED_MPS = 6.0


def scripted_action(obs, direction):
    """Fly along `direction` (unit, world) at SPEED_MPS (tests/scripted_flight.py)."""
    return velocity_action(obs, direction, SPEED_MPS, PLATFORM)


def test_cpu_env_over_variants_keeps_a_fixed_checkpoint_store():
    assert "MjQuad-ForestRandom-v0" in env_ids()
    mjquad.envs.register_envs()
    assert gymnasium.spec("MjQuad-ForestRandom-v0").entry_point == "mjquad.backends.mujoco_cpu:make_env"
    # Every pass of a checkpoint would store the state if the store recorded anything.
    env = make_cpu_env("MjQuad-ForestRandom-v0", num_variants=3,
                       checkpoint_store_probability=1.0)
    assert env.world.track_names == ("forest_random_0", "forest_random_1", "forest_random_2")
    assert env.world.fixed_checkpoints and env.world.context.trunks.max_trunks == 52
    obs, info = env.reset(seed=0)
    assert obs.shape == (34,) and np.all(np.isfinite(obs))
    assert info["track"] in env.world.track_names
    store = env.runner.checkpoints
    assert store.position_m.shape[:2] == (1, 3)
    before = [np.array(field) for field in store]
    passed = 0
    for _ in range(100):
        obs, reward, terminated, truncated, info = env.step(
            scripted_action(obs, obs[12:15] / np.linalg.norm(obs[12:15])))
        assert info["track"].startswith("forest_random_") and np.isfinite(reward)
        passed += info["checkpoint_passed"] >= 0
        if terminated or truncated:
            obs, _ = env.reset()
    assert passed >= 2  # measured 3 (the path winds; 1 s of flight)
    assert env.runner.checkpoints.position_m.shape[0] == 1
    for field, old in zip(env.runner.checkpoints, before):
        np.testing.assert_array_equal(field, old)


def test_vector_env_pins_tracks():
    env = make_cpu_vector_env("MjQuad-ForestRandom-v0", 3, num_variants=3, eval_mode=True,
                              nthread=1)
    bank = env.world.bank
    pins = np.array([2, 0, 1])
    env.runner.pin_tracks(pins)
    for seed in range(4):
        env.reset(seed=10 * seed)
        np.testing.assert_array_equal(env.runner.state.track_id, pins)
        np.testing.assert_allclose(env.physics.read().position_m,
                                   np.asarray(bank.start_position_m)[pins], rtol=0, atol=1e-12)
    # Unpinned, the same seeds draw other tracks (so the pins did something).
    env.runner.pin_tracks(None)
    drawn = set()
    for seed in range(4):
        env.reset(seed=10 * seed)
        drawn.add(tuple(env.runner.state.track_id.tolist()))
    assert drawn - {tuple(pins)}
    for bad in ([0, 1, 3], [-1, 0, 1], [0, 1]):
        with pytest.raises(ValueError, match="pin_tracks"):
            env.runner.pin_tracks(bad)
    env.close()


# ----- CPU vs MJX -----

# Bank order: the flown track is index 1, so the per-track lookups on MJX are exercised.
# Tolerances: tests/parity.py. Worst cases measured on this flight: velocity 1.6e-5, rotation
# 1.9e-6, waypoint 9.5e-6, visible point 1.0e-5, depth 2.0e-4; reward terms: progress 7.5e-4
# (1.7e-4 beyond rtol), waypoint 1.1e-4 at 95, all others < 2e-5.
PARITY_SEEDS = (5, 8)
MAX_STEPS = 150


@pytest.fixture(scope="module")
def parity_world():
    config = dataclasses.replace(default_task_config(), eval_mode=True, randomize_drag=False,
                                 checkpoint_reset_probability=0.0)
    return variants_world(sample_forest_variants(PARITY_SEEDS), config)


@pytest.fixture(scope="module")
def cpu_flight(parity_world):
    """Scripted flight on the CPU towards the first waypoint, then straight on, with the state
    after the reset and after every step."""
    cpu = MjQuadEnv((), world=parity_world)
    positions, quaternions = [], []

    def record(env):
        state = env.physics.read()
        positions.append(state.position_m[0])
        quaternions.append(state.quaternion[0])

    flight = fly_through_first_waypoint(cpu, SPEED_MPS, PLATFORM, MAX_STEPS, on_step=record)
    return dict(flight, track_id=int(cpu.runner.state.track_id[0]),
                position_m=np.array(positions), quaternion=np.array(quaternions))


@pytest.fixture(scope="module")
def mjx_env(parity_world):
    return MjxQuadEnv((), world=parity_world)  # ~4 s


@pytest.fixture(scope="module")
def mjx_replay(cpu_flight, mjx_env):
    """The CPU actions replayed open-loop on MJX (~15 s, most of it compiling the step)."""
    return replay_on_mjx(mjx_env, cpu_flight["actions"], variant=cpu_flight["track_id"])


def test_parity_case_passes_a_waypoint_then_hits_a_trunk(cpu_flight):
    infos = cpu_flight["infos"]
    assert cpu_flight["track_id"] == 1
    passed_at = [t for t, info in enumerate(infos) if info["waypoint_passed"]]
    assert len(passed_at) == 1 and 110 <= passed_at[0] <= 140  # measured 127
    assert cpu_flight["terminated"][-1] and not cpu_flight["terminated"][:-1].any()
    assert infos[-1]["collision"] and 130 <= len(infos) <= MAX_STEPS  # measured 146
    assert cpu_flight["obs"][:, 18:34].min() < 0.5  # trunks seen up close (measured 0.24)


def test_mjx_reset_and_depths_match_cpu(cpu_flight, mjx_env):
    """Fast cousin of the replay below: the MJX reset of the CPU's track, and MJX's pooled
    depths cast at every state the CPU flight visited, against the CPU observations."""
    env, track_id = mjx_env, cpu_flight["track_id"]
    assert env.depth_caster == "trunk_rays" and env.num_variants == 2
    state = jax.jit(lambda rng: env.reset(rng, variant=track_id))(jax.random.PRNGKey(0))
    assert state.checkpoints is None and state.checkpoint_depths_m is None
    assert int(state.info["track_id"]) == track_id
    assert_observations_agree(np.asarray(state.obs), cpu_flight["obs"][0], "reset ")  # < 2e-6

    @jax.jit
    def pooled(position, quaternion):
        tracks = jnp.full(position.shape[0], track_id)
        return env.pooled_depths(jax.vmap(env.cast_depths)(position, quaternion, tracks))

    depth = np.asarray(pooled(jnp.asarray(cpu_flight["position_m"], jnp.float32),
                              jnp.asarray(cpu_flight["quaternion"], jnp.float32)))
    error = np.abs(depth - cpu_flight["obs"][:, 18:34]).max()
    assert error < 1e-2  # measured 2.9e-6 (float32 rounding of the same states)
    # Another track's trunks read differently (the track id reaches the rays).
    other = np.asarray(jax.jit(jax.vmap(env.cast_depths))(
        jnp.asarray(cpu_flight["position_m"], jnp.float32),
        jnp.asarray(cpu_flight["quaternion"], jnp.float32),
        jnp.zeros(len(depth), int)))
    assert np.abs(env.pooled_depths(other) - cpu_flight["obs"][:, 18:34]).max() > 1.0  # 10.0


@pytest.mark.slow
def test_parity_observations_rewards_and_terminations(cpu_flight, mjx_replay):
    assert_observations_agree(mjx_replay["obs"], cpu_flight["obs"])
    assert_steps_agree(cpu_flight["infos"], cpu_flight["terminated"], mjx_replay)
    metrics = mjx_replay["metrics"]
    assert metrics["depth_geoms_culled"].max() == 0
    assert 1 <= metrics["depth_geoms_in_range"].max() <= TRUNK_CANDIDATES  # measured 11


def test_random_world_seeds_and_mjx_make_env_refuses_tracks():
    # The builder behind both backends' make_env and make_vector_env.
    world = get_spec("MjQuad-ForestRandom-v0").world(num_variants=2, first_seed=5,
                                                      time_limit_s=3.0)
    assert world.track_names == ("forest_random_5", "forest_random_6")
    assert world.config.time_limit_s == 3.0 and world.bank.num_tracks == 2
    assert world.context.trunks.xy_m.shape == (2, DIST.max_trunks, 2)
    np.testing.assert_array_equal(world.bank.start_position_m[0],
                                  sample_forest_variant(5).track.start_position)
    with pytest.raises(ValueError, match="num_variants"):
        make_mjx_env("MjQuad-ForestRandom-v0", track="forest_random_0")
    # Their store records nothing, so failure-focused starts would change nothing: refused.
    with pytest.raises(ValueError, match="checkpoint_failure_focus = 0.5 needs a checkpoint "
                                         "store that records states"):
        get_spec("MjQuad-ForestRandom-v0").world(num_variants=2, first_seed=5,
                                                 checkpoint_failure_focus=0.5)


# ----- evaluation -----

class HoverPilot:
    """Holds the hover thrust, no rates (a pilot that passes no waypoint)."""

    name = "hover"
    observation = "depth"

    def start(self, world, track, num_envs: int) -> None:
        self.num_envs = num_envs

    def act(self, observation, physics, time_s: float) -> np.ndarray:
        action = np.zeros((len(observation), 4))
        action[:, 0] = 2.0 * PLATFORM.hover_thrust_n / PLATFORM.collective_thrust_max_n - 1.0
        return action


def test_evaluate_unseen_forests_and_markdown(tmp_path):
    config = dataclasses.replace(default_task_config(), time_limit_s=0.5)
    evaluation = evaluate_unseen_forests(HoverPilot(), num_forests=3, runs=2, config=config,
                                         nthread=1)
    variants = sample_forest_variants(range(HELD_OUT_FIRST_SEED, HELD_OUT_FIRST_SEED + 3))
    runs = evaluation.runs
    assert len(runs) == 6 and [r.run for r in runs] == list(range(6))
    for index, result in enumerate(runs):
        forest = variants[index // 2]  # run r of forest f is environment 2 f + r
        assert result.waypoint_count == len(forest.track.waypoint_positions)
        assert result.outcome in OUTCOMES and not result.success
        assert result.outcome == "timeout" and result.end_time_s == pytest.approx(0.5)
        assert result.waypoints_passed == 0
        # It hovered at its own forest's start (the pins follow the forest order; the three
        # starts are >= 1.46 m apart). Exact hover at rest: measured 0.
        np.testing.assert_allclose(result.end_position_m, forest.track.start_position, atol=1e-6)
    summary = evaluation.summary
    assert summary.track == f"forest_random[{HELD_OUT_FIRST_SEED}:{HELD_OUT_FIRST_SEED + 3}]"
    assert summary.runs == 6 and summary.success_rate == 0.0
    assert summary.waypoint_count == pytest.approx(
        np.mean([len(v.track.waypoint_positions) for v in variants]))

    rows = [_row("hover", None, summary.track, runs),
            GeneralizationRow("policy-a", 7.5, "forest_eval", 10, 0.4, 3.25, 4.5, 0.625, 8.0)]
    assert rows[0].runs == 6 and rows[0].success_rate == 0 and rows[0].waypoint_share == 0
    table = markdown_rows(rows).strip().splitlines()
    assert len(table) == 2 + len(rows)
    cells = [[cell.strip() for cell in line.strip("|").split("|")] for line in table]
    assert all(len(row) == 9 for row in cells)
    assert cells[2][:5] == ["hover", "–", summary.track, "6", "0%"]
    assert cells[2][6] == "–" and cells[2][8] == "–"
    assert cells[3] == ["policy-a", "7.5", "forest_eval", "10", "40%", "3.25", "4.50", "62%",
                        "8.00"]
    # The files of `mjquad generalize --out`: the same table, and one CSV row per table row.
    markdown, csv_path = write_generalization(tmp_path / "out", rows)
    assert markdown.read_text() == markdown_rows(rows)
    with csv_path.open() as handle:
        written = list(csv.DictReader(handle))
    assert [row["pilot"] for row in written] == ["hover", "policy-a"]
    assert written[1]["success_rate"] == "0.4" and written[1]["waypoint_share"] == "0.625"
    assert written[0]["trained_speed_limit_mps"] == ""


def test_a_baseline_flies_each_unseen_forest_on_its_own_plan():
    """The polynomial baseline plans for one track, so it flies the forests one at a time: in
    1 s each run heads for its own forest's first waypoint (the plan of another forest would
    not). Two forests x 2 runs."""
    config = default_task_config(time_limit_s=1.0)
    evaluation = evaluate_unseen_forests("polynomial", num_forests=2, runs=2, config=config)
    variants = sample_forest_variants(range(HELD_OUT_FIRST_SEED, HELD_OUT_FIRST_SEED + 2))
    assert [result.run for result in evaluation.runs] == [0, 1, 2, 3]
    assert [result.seed for result in evaluation.runs] == [0, 1, 2, 3]
    for result in evaluation.runs:
        track = variants[result.run // 2].track
        start, first = track.start_position, track.waypoint_positions[0]
        end = np.asarray(result.end_position_m)
        assert result.waypoint_count == track.num_waypoints
        # Moved towards its own first waypoint (measured: 2.86-2.93 m closer than the start).
        assert np.linalg.norm(first - end) < np.linalg.norm(first - start) - 0.5


# ----- trained speed limit -----

SCHEDULE = [[0.0, 5.0], [0.5, 7.5], [0.625, 10.0]]


def _policy(env_config, metadata, format_version=2):
    return Policy(layers=[(np.zeros((34, 4)), np.zeros(4))], activation="relu",
                  log_std=np.zeros(4), obs_mean=np.zeros(34), obs_var=np.ones(34),
                  env_config=env_config, metadata=metadata, format_version=format_version)


def test_trained_speed_limit(tmp_path):
    # Format 2: the stored TaskConfig's schedule at its own training progress.
    stored = {"speed_limit_schedule": SCHEDULE, "training_progress": 0.6}
    pilot = PolicyPilot(_policy(stored, {}), name="p")
    assert trained_speed_limit(pilot) == 7.5
    saved = _policy({**stored, "observation": "depth"}, {}).save(tmp_path / "p.npz")
    assert trained_speed_limit(PolicyPilot(Policy.load(saved))) == 7.5  # through JSON
    # The curriculum's own lookup at the same progress (starts inclusive).
    config = TaskConfig(speed_limit_schedule=tuple(map(tuple, SCHEDULE)))
    for progress in (0.0, 0.49, 0.5, 0.624, 0.625, 1.0):
        pilot = PolicyPilot(_policy({"speed_limit_schedule": SCHEDULE,
                                     "training_progress": progress}, {}))
        assert trained_speed_limit(pilot) == config.speed_limit_mps(progress)
    # Format 1 (the shipped files) kept the progress in the metadata.
    old = _policy({"speed_limit_schedule": SCHEDULE}, {"training_progress": 0.6}, format_version=1)
    assert trained_speed_limit(PolicyPilot(old)) == 7.5
    assert trained_speed_limit(PolicyPilot(_policy({"speed_limit_schedule": SCHEDULE}, {},
                                                   format_version=1))) is None
    assert trained_speed_limit(PolicyPilot(_policy({"speed_limit_schedule": SCHEDULE}, {}))) is None
    assert trained_speed_limit(PolicyPilot(_policy({}, {"training_progress": 0.6}))) is None
    assert trained_speed_limit(HoverPilot()) is None


def test_the_cache_returns_the_drawn_variant_and_redraws_a_damaged_file():
    from mjquad.scene.random_forest import cache_dir, cached_forest_variant

    seed = 4321
    fresh = sample_forest_variant(seed)
    path = cache_dir() / f"{seed}.npz"
    path.unlink(missing_ok=True)
    first = cached_forest_variant(seed)  # draws and writes
    assert path.is_file()
    again = cached_forest_variant(seed)  # reads
    for variant in (first, again):
        np.testing.assert_array_equal(variant.trunk_xy_m, fresh.trunk_xy_m)
        np.testing.assert_array_equal(variant.trunk_radius_m, fresh.trunk_radius_m)
        np.testing.assert_array_equal(variant.track.guiding_path, fresh.track.guiding_path)
        np.testing.assert_array_equal(variant.track.waypoint_positions,
                                      fresh.track.waypoint_positions)
        assert variant.track.start_yaw_rad == fresh.track.start_yaw_rad
        assert variant.track.name == fresh.track.name == f"forest_random_{seed}"
    path.write_bytes(b"not an npz file")
    redrawn = cached_forest_variant(seed)
    np.testing.assert_array_equal(redrawn.trunk_xy_m, fresh.trunk_xy_m)
    np.testing.assert_array_equal(np.load(path)["trunk_xy_m"], fresh.trunk_xy_m)  # replaced


def test_speed_sweep_flies_the_polynomial_at_each_mean_speed_and_plots(tmp_path, capsys):
    from mjquad.cli import main

    plot = tmp_path / "sweep.png"
    assert main(["generalize", "--policy", "polynomial", "--forests", "1",
                 "--polynomial-speeds", "3", "--plot", str(plot), "--out", str(tmp_path)]) == 0
    with (tmp_path / "generalization.csv").open() as handle:
        rows = {row["pilot"]: row for row in csv.DictReader(handle)}
    assert list(rows) == ["polynomial", "polynomial@3"]
    # The same forest, once at the fastest feasible plan and once slowed to 3 m/s mean
    # (measured 2.99 m/s; uncapped 5.2-7 m/s on the held-out forests).
    assert float(rows["polynomial@3"]["mean_speed_mps"]) == pytest.approx(3.0, rel=0.02)
    assert float(rows["polynomial"]["mean_speed_mps"]) > 4.0
    assert rows["polynomial@3"]["success_rate"] == "1.0"
    assert plot.stat().st_size > 10_000
    assert f"wrote {plot}" in capsys.readouterr().out
