"""MjQuad-MixedRandom: the drawn variants (clearances, ranges, yaw, walls, gates, blocks), the
analytic SDF of leaning capsules, turned boxes, floor and ceiling against the primitive union, the depth rays against
mj_ray (NumPy, float64) and JAX (float32, culled), the culling bound, a turn of the world that
leaves the depth_heading observation unchanged, and CPU-vs-MJX parity of a scripted flight."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import mjquad  # noqa: F401  (loads the CTBR plugin)
from parity import assert_observations_agree, assert_steps_agree, fly_through_first_waypoint, \
    replay_on_mjx
from mjquad.backends.mjx import MjxQuadEnv
from mjquad.backends.mjx import make_env as make_mjx_env
from mjquad.backends.mujoco_cpu import MjQuadEnv
from mjquad.backends.mjx_rays import BOUND_MARGIN_M
from mjquad.backends.obstacle_rays import BOX_CANDIDATES, CAPSULE_CANDIDATES, cast_obstacle_rays
from mjquad.envs import env_ids, get_spec
from mjquad.quad.depth import ray_directions_body
from mjquad.quad.model import DepthCameraConfig
from mjquad.quad.params import load_platform
from mjquad.scene.random_mixed import MixedDistribution, planning_sdf, sample_mixed_variants
from mjquad.sdf.analytic import Primitives
from mjquad.task.config import default_task_config
from mjquad.task.mixed_obstacles import (NO_CEILING_M, TrackObstacles, obstacle_set,
                                         obstacle_set_as, obstacles_sdf)
from mjquad.world.mixed_random import HELD_OUT_FIRST_SEED, variants_world

DIST = MixedDistribution()
PLATFORM = load_platform()
MAX_RANGE_M = 10.0
SEEDS = range(16)


@pytest.fixture(scope="module")
def bank():
    return sample_mixed_variants(SEEDS)


def _hand_made() -> TrackObstacles:
    """Two leaning capsules, two turned boxes and a ceiling at 5 m."""
    return TrackObstacles(
        capsule_start_m=np.array([[0.0, 0.0, 0.0], [3.0, -2.0, 0.0]]),
        capsule_end_m=np.array([[2.0, 1.0, 9.0], [2.0, -1.5, 9.0]]),
        capsule_radius_m=np.array([0.3, 0.15]),
        box_centre_m=np.array([[-3.0, 2.0, 1.5], [1.0, 4.0, 3.0]]),
        box_half_m=np.array([[1.0, 0.2, 1.5], [0.5, 0.5, 0.1]]),
        box_yaw_rad=np.array([0.4, -1.2]),
        ceiling_m=5.0)


def _primitives(track: TrackObstacles) -> Primitives:
    boxes = [(c, Rotation.from_euler("z", yaw).as_matrix(), h) for c, h, yaw in
             zip(track.box_centre_m, track.box_half_m, track.box_yaw_rad)]
    capsules = list(zip(track.capsule_start_m, track.capsule_end_m, track.capsule_radius_m))
    planes = [((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))]
    if track.ceiling_m is not None:
        planes.append(((0.0, 0.0, track.ceiling_m), (0.0, 0.0, -1.0)))
    return Primitives.build(boxes=boxes, capsules=capsules, planes=planes)


def test_sdf_equals_the_primitive_union_numpy_and_jax():
    track = _hand_made()
    stacked = obstacle_set([track, track._replace(ceiling_m=None)], max_capsules=5, max_boxes=4)
    rng = np.random.default_rng(0)
    points = rng.uniform([-6, -4, -0.5], [6, 6, 6], (2, 500, 3))
    ours = obstacles_sdf(stacked, np.array([0, 1]), points)
    np.testing.assert_allclose(ours[0], _primitives(track).sdf(points[0]), atol=1e-12)
    np.testing.assert_allclose(ours[1], _primitives(track._replace(ceiling_m=None)).sdf(points[1]),
                               atol=1e-12)
    assert (ours[0] < 0).sum() > 20  # points inside obstacles too (signed)
    on_jax = obstacles_sdf(obstacle_set_as(stacked, jnp), jnp.array([0, 1]),
                           jnp.asarray(points, jnp.float32), jnp)
    np.testing.assert_allclose(np.asarray(on_jax), ours, atol=2e-5)
    assert stacked.ceiling_m[1] == NO_CEILING_M


def _mjcf(track: TrackObstacles) -> str:
    geoms = ['<geom name="ground" type="plane" size="0 0 1"/>']
    if track.ceiling_m is not None:
        geoms.append(f'<geom name="ceiling" type="plane" size="0 0 1" '
                     f'pos="0 0 {float(track.ceiling_m)!r}" euler="{math.pi!r} 0 0"/>')
    for i, (a, b, r) in enumerate(zip(track.capsule_start_m, track.capsule_end_m,
                                      track.capsule_radius_m)):
        ends = " ".join(repr(float(v)) for v in (*a, *b))
        geoms.append(f'<geom name="c{i}" type="capsule" fromto="{ends}" size="{float(r)!r}"/>')
    for i, (c, h, yaw) in enumerate(zip(track.box_centre_m, track.box_half_m, track.box_yaw_rad)):
        geoms.append(f'<geom name="b{i}" type="box" pos="{" ".join(repr(float(v)) for v in c)}" '
                     f'size="{" ".join(repr(float(v)) for v in h)}" euler="0 0 {float(yaw)!r}"/>')
    return ('<mujoco><compiler angle="radian"/><worldbody>' + "".join(geoms)
            + "</worldbody></mujoco>")


def _mj_ray_reference(track, origins, directions):
    model = mujoco.MjModel.from_xml_string(_mjcf(track))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    geom = np.zeros(1, np.int32)
    reference = np.array([mujoco.mj_ray(model, data, o, v, None, 1, -1, geom)
                          for o, v in zip(origins, directions)])
    return np.where(reference > MAX_RANGE_M, -1.0, reference)


@pytest.mark.parametrize("which", ["hand_made", "variant_3", "variant_5", "variant_9"])
def test_obstacle_rays_equal_mj_ray_float64(bank, which):
    track = _hand_made() if which == "hand_made" else bank[int(which[-1])].obstacles
    rng = np.random.default_rng(7)
    count = 300
    if which == "hand_made":
        origins = rng.uniform([-6, -4, 0.2], [6, 6, 4.8], (count, 3))
    else:
        origins = rng.uniform(DIST.bounds_lo * [0.6, 0.6, 1] + [0, 0, 0.2],
                              DIST.bounds_hi * [0.6, 0.6, 0.6], (count, 3))
    directions = rng.normal(size=(count, 3))
    directions[: count // 2, 2] *= 0.2
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    origins = origins[obstacles_sdf(obstacle_set([track]), np.zeros(1, int), origins[None])[0] > 0]
    directions = directions[: len(origins)]
    result, _, culled = cast_obstacle_rays(obstacle_set([track]), np.zeros(len(origins), int),
                                           origins, directions[:, None, :], MAX_RANGE_M)
    reference = _mj_ray_reference(track, origins, directions)
    assert np.all(culled == 0) and (reference > 0).sum() > 50 and (reference < 0).sum() > 10
    np.testing.assert_array_equal(result[:, 0] < 0, reference < 0)
    np.testing.assert_allclose(result[:, 0], reference, rtol=0, atol=1e-9)


def test_obstacle_rays_jax_float32_with_culling_match_numpy(bank):
    stacked = obstacle_set([v.obstacles for v in bank[:4]], DIST.max_capsules, DIST.max_boxes)
    config = default_task_config()
    body = ray_directions_body(DepthCameraConfig(fovy_deg=config.depth_fov_deg,
                                                 pitch_deg=config.depth_pitch_deg,
                                                 max_range_m=config.depth_max_range_m))
    rng = np.random.default_rng(1)
    count = 128
    origins = rng.uniform(DIST.bounds_lo * 0.6 + [0, 0, 0.5], DIST.bounds_hi * 0.6,
                          (count, 3)).astype(np.float32)
    rotations = Rotation.random(count, random_state=3).as_matrix()
    directions = np.einsum("nij,rj->nri", rotations, body).astype(np.float32)
    track_id = rng.integers(0, 4, count)
    reference, in_range, _ = cast_obstacle_rays(stacked, track_id, origins.astype(np.float64),
                                                directions.astype(np.float64), MAX_RANGE_M)
    on_jax = obstacle_set_as(stacked, jnp)
    distance, jax_in_range, culled = jax.jit(lambda o, v, t: cast_obstacle_rays(
        on_jax, t, o, v, MAX_RANGE_M, jnp, (CAPSULE_CANDIDATES, BOX_CANDIDATES)))(
        jnp.asarray(origins), jnp.asarray(directions), jnp.asarray(track_id))
    distance = np.asarray(distance)
    assert CAPSULE_CANDIDATES < DIST.max_capsules  # the culled path (top_k) is the one tested
    np.testing.assert_array_equal(np.asarray(jax_in_range), in_range)
    assert int(np.max(culled)) == 0
    assert 0.2 < np.mean(reference > 0) < 0.95
    inside = np.asarray(obstacles_sdf(stacked, track_id, origins[:, None].astype(float)))[:, 0] < 0
    keep = ~inside
    np.testing.assert_array_equal(distance[keep] < 0, reference[keep] < 0)
    np.testing.assert_allclose(distance[keep], reference[keep], rtol=0, atol=1e-3)


def test_culling_bound_holds_on_the_variants(bank):
    """Capsules within ray range of 2,000 points of each variant's flight volume: at most
    CAPSULE_CANDIDATES, so the JAX culling drops none (boxes are never culled)."""
    from mjquad.task.mixed_obstacles import capsule_distances

    rng = np.random.default_rng(2)
    most = 0
    for variant in bank:
        o = variant.obstacles
        points = rng.uniform(DIST.bounds_lo, DIST.bounds_hi, (2000, 3))
        gap = capsule_distances(points, o.capsule_start_m[None], o.capsule_end_m[None],
                                o.capsule_radius_m[None])  # (P, c)
        most = max(most, int(np.sum(gap - BOUND_MARGIN_M <= MAX_RANGE_M, axis=-1).max()))
    assert 10 <= most <= CAPSULE_CANDIDATES


def _distance_to_polyline(points, path):
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", points[:, None] - a, ab) / np.sum(ab * ab, -1), 0, 1)
    return np.linalg.norm(points[:, None] - (a + t[..., None] * ab), axis=-1).min(axis=-1)


def test_tracks_keep_their_clearances_and_ranges(bank):
    radius = PLATFORM.collision_radius_m
    yaws, ceilings, boxes, gates = [], [], [], []
    for variant in bank:
        track, obstacles = variant.track, variant.obstacles
        stacked = obstacle_set([obstacles])
        points = np.vstack([track.start_position, track.waypoint_positions])
        sdf = obstacles_sdf(stacked, np.zeros(1, int), points[None])[0]
        gated = np.zeros(len(points), bool)
        gated[1 + np.asarray(variant.gate_waypoints, int)] = True
        # Gate bars frame their waypoint on purpose; all else keeps the full clearance.
        assert sdf[~gated].min() >= radius + DIST.waypoint_margin_m - 1e-9
        assert sdf[gated].min(initial=9) >= DIST.gate_inner_half_range_m[0] - 1e-9
        boxes.append(len(obstacles.box_yaw_rad))
        gates.append(len(variant.gate_waypoints))
        z = track.waypoint_positions[:, 2]
        assert np.all((z >= 1.0) & (z <= 4.0))
        assert 2 <= len(z) <= 6
        path = track.guiding_path
        fine = np.concatenate([np.linspace(p, q, 20) for p, q in zip(path[:-1], path[1:])])
        path_sdf = obstacles_sdf(stacked, np.zeros(1, int), fine[None])[0]
        # The planner keeps radius + min margin on a grid of 0.2 m (trilinear): 5 cm slack.
        assert path_sdf.min() >= radius + DIST.planner_min_margin_m - 0.05
        assert _distance_to_polyline(points, path).max() < 1e-6  # through every waypoint
        assert np.all(np.abs(path[:, :2]) <= DIST.world_half_m)
        if obstacles.ceiling_m is not None:
            gap = obstacles.ceiling_m - points[:, 2].max()
            assert 2.5 <= gap <= 3.0
            ceilings.append(gap)
        tilt = np.degrees(np.arccos(np.abs(
            (obstacles.capsule_end_m - obstacles.capsule_start_m)[:, 2]
            / np.linalg.norm(obstacles.capsule_end_m - obstacles.capsule_start_m, axis=-1))))
        assert tilt.max(initial=0) <= DIST.max_tilt_deg + 1e-9
        yaws.append(variant.yaw_rad)
    assert 3 <= len(ceilings) <= 13  # half of 16, drawn
    assert np.ptp(yaws) > np.pi  # directions of travel all around
    assert sum(b > 0 for b in boxes) >= 8 and sum(g > 0 for g in gates) >= 4
    assert max(boxes) <= DIST.max_boxes <= BOX_CANDIDATES  # boxes are never culled


def test_planning_sdf_equals_the_analytic_sdf_below_its_cap(bank):
    obstacles = bank[4].obstacles
    # The planner works in the local frame: turn the variant back.
    back = Rotation.from_euler("z", -bank[4].yaw_rad).as_matrix()
    local = obstacles._replace(capsule_start_m=obstacles.capsule_start_m @ back.T,
                               capsule_end_m=obstacles.capsule_end_m @ back.T,
                               box_centre_m=obstacles.box_centre_m @ back.T,
                               box_yaw_rad=obstacles.box_yaw_rad - bank[4].yaw_rad)
    grid = planning_sdf(local, DIST)
    ix = np.stack(np.meshgrid(*(np.arange(0, n, 3) for n in grid.values.shape), indexing="ij"),
                  -1).reshape(-1, 3)
    points = grid.origin + grid.spacing_m * ix
    exact = obstacles_sdf(obstacle_set([local]), np.zeros(1, int), points[None])[0]
    values = grid.values[tuple(ix.T)]
    below = exact < DIST.planning_sdf_cap_m
    np.testing.assert_allclose(values[below], exact[below], atol=1e-9)
    np.testing.assert_allclose(values[~below], DIST.planning_sdf_cap_m)


def _turned_variant(variant, angle):
    """The same variant with the world turned by `angle` about z (obstacles and track)."""
    turn = Rotation.from_euler("z", angle).as_matrix()
    o = variant.obstacles
    obstacles = o._replace(capsule_start_m=o.capsule_start_m @ turn.T,
                           capsule_end_m=o.capsule_end_m @ turn.T,
                           box_centre_m=o.box_centre_m @ turn.T,
                           box_yaw_rad=o.box_yaw_rad + angle)
    t = variant.track
    track = dataclasses.replace(
        t, start_position=t.start_position @ turn.T, start_yaw_rad=t.start_yaw_rad + angle,
        waypoint_positions=t.waypoint_positions @ turn.T,
        waypoint_directions=t.waypoint_directions @ turn.T, guiding_path=t.guiding_path @ turn.T)
    return variant._replace(obstacles=obstacles, track=track)


def test_turning_the_world_leaves_the_depth_heading_episode_unchanged(bank):
    """A scripted flight in a variant and in the same variant turned by 1.1 rad: the first
    depth_heading observations agree to 1e-5 (rays, SDF and guidance all turn with the world),
    and the flights stay together (rounding of the turned physics grows over the closed loop),
    while the world-frame depth observation differs."""
    config = dataclasses.replace(default_task_config(), observation="depth_heading",
                                 eval_mode=True, randomize_drag=False,
                                 checkpoint_reset_probability=0.0)
    variant = bank[6]
    flights = []
    for angle in (0.0, 1.1):
        world = variants_world([_turned_variant(variant, angle)], config)
        flights.append(fly_through_first_waypoint(MjQuadEnv((), world=world), 4.0, PLATFORM, 60))
    obs = [f["obs"] for f in flights]
    assert len(obs[0]) == len(obs[1]) == 61
    np.testing.assert_allclose(obs[1][0], obs[0][0], atol=1e-5)
    np.testing.assert_allclose(obs[1], obs[0], atol=2e-2)  # measured 3.5e-3 after 60 steps
    world = variants_world([variant], dataclasses.replace(config, observation="depth"))
    plain = MjQuadEnv((), world=world).reset(seed=0)[0]
    turned = MjQuadEnv((), world=variants_world([_turned_variant(variant, 1.1)], dataclasses.replace(
        config, observation="depth"))).reset(seed=0)[0]
    assert np.abs(plain[:18] - turned[:18]).max() > 0.5


def test_random_world_and_ids():
    assert "MjQuad-MixedRandom-v0" in env_ids()
    world = get_spec("MjQuad-MixedRandom-v0").world(num_variants=2, first_seed=3,
                                                     time_limit_s=3.0)
    assert world.track_names == ("mixed_random_3", "mixed_random_4")
    assert world.context.trunks.capsule_radius_m.shape == (2, DIST.max_capsules)
    assert HELD_OUT_FIRST_SEED == 1_000_000
    with pytest.raises(ValueError, match="num_variants"):
        make_mjx_env("MjQuad-MixedRandom-v0", track="mixed_random_0")


PARITY_SEEDS = (9, 5)


@pytest.fixture(scope="module", params=["depth_heading", "depth_heading_fine"])
def parity_flight(request):
    config = dataclasses.replace(default_task_config(), observation=request.param,
                                 eval_mode=True, randomize_drag=False,
                                 checkpoint_reset_probability=0.0)
    world = variants_world(sample_mixed_variants(PARITY_SEEDS), config)
    cpu = MjQuadEnv((), world=world)
    cpu.runner.pin_tracks(np.array([0]))
    flight = fly_through_first_waypoint(cpu, 5.0, PLATFORM, 150)
    return world, flight


def test_cpu_and_mjx_agree_on_a_scripted_flight(parity_flight):
    world, flight = parity_flight
    env = MjxQuadEnv((), world=world)
    assert env.depth_caster == "obstacle_rays"
    replay = replay_on_mjx(env, flight["actions"], variant=0)
    assert_observations_agree(replay["obs"], flight["obs"])
    assert_steps_agree(flight["infos"], flight["terminated"], replay)
    assert replay["metrics"]["depth_geoms_culled"].max() == 0
    depths = flight["obs"][:, 18:]
    assert depths.shape[1] == {"depth_heading": 16, "depth_heading_fine": 36}[
        world.config.observation.value]
    assert depths.min() < 5.0  # obstacles seen on the way


def test_generalize_flies_a_pilot_on_held_out_mixed_variants():
    """The hover baseline (no policy file needed) on 2 held-out variants: one run each, counted
    with each variant's own waypoint count."""
    from mjquad.evaluation.generalize import evaluate_unseen_forests
    from mjquad.evaluation.pilots import load_pilot

    evaluation = evaluate_unseen_forests(load_pilot("polynomial"), num_forests=2,
                                         family="MixedRandom",
                                         config=default_task_config(time_limit_s=4.0))
    assert evaluation.summary.track == f"mixed_random[{HELD_OUT_FIRST_SEED}:{HELD_OUT_FIRST_SEED + 2}]"
    variants = sample_mixed_variants(range(HELD_OUT_FIRST_SEED, HELD_OUT_FIRST_SEED + 2))
    assert [r.waypoint_count for r in evaluation.runs] == [
        len(v.track.waypoint_positions) for v in variants]
    assert len(evaluation.runs) == 2
    assert sum(r.waypoints_passed for r in evaluation.runs) >= 1  # the planner's path is flown
