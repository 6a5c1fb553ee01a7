"""One control step of the task, shared by the MuJoCo CPU and the MJX backends.

A backend owns the physics and the ray casting; after its substeps it hands the new physics state
and the 144 ray distances to `task_step`, which returns everything else: the next task state, the
observation, the reward and its terms, the end-of-episode flags and the updated checkpoint store.
`begin_episodes` does the same for the first observation after a reset. Both take the array
module `xp` (numpy or jax.numpy), work on a leading batch dimension N and are jittable: the
config is static (Python values), everything else is arrays. With NumPy the search for the
furthest visible path point and the SDF run compiled, with the same result: through the scene's
grid (mjquad/sdf/line_of_sight.c, trilinear.c) or past each environment's own obstacles
(mjquad/sdf/trunk_sight.c, obstacle_sight.c), and so do the closest path point and the depth
pooling (mjquad/task/task_math.c); `compiled=False` asks for the array expressions (the
reference the tests compare with), and a missing library raises
mjquad.compiled.CompiledLibraryError.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from mjquad.sdf.grid import furthest_visible_point_compiled, sdf_value
from mjquad.task.checkpoints import (
    CheckpointStore,
    EpisodeStart,
    failed_checkpoint,
    passed_checkpoint,
    record_checkpoints,
    record_failures,
)
from mjquad.task.compiled import closest_point_on_paths, pool_depths_world
from mjquad.task.config import TaskConfig
from mjquad.task.mixed_obstacles import ObstacleSet, obstacles_sdf
from mjquad.task.obstacles import trunk_set_as, trunks_sdf
from mjquad.task.procedural_sight import (
    obstacles_furthest_visible_point,
    obstacles_sdf_compiled,
    trunks_furthest_visible_point,
    trunks_sdf_compiled,
)
from mjquad.task.observation import (
    build_observation,
    observation_block_rays,
    pool_depths,
    rotation_matrix_from_quaternion,
)
from mjquad.task.reward import REWARD_TERMS, reward_terms, scale_terms
from mjquad.task.termination import END_REASONS, Termination, state_is_finite, termination_flags
from mjquad.task.tracks import TrackBank, track_path
from mjquad.track.geometry import closest_point_on_path, furthest_visible_point, waypoint_crossing


class PhysicsState(NamedTuple):
    """The drone's state after the physics substeps, per environment."""

    position_m: object  # (N, 3) world
    quaternion: object  # (N, 4) [w, x, y, z] body to world
    velocity_mps: object  # (N, 3) world
    body_rates_radps: object  # (N, 3) body frame
    rotor_speeds_radps: object  # (N, 4)


class TaskState(NamedTuple):
    """What the task remembers between steps, per environment."""

    track_id: object  # (N,) int32
    next_waypoint: object  # (N,) int32, == waypoint count after the last one
    prev_position_m: object  # (N, 3) position after the previous step
    prev_arclength_m: object  # (N,) guiding-path arclength of the previous closest point
    # (N,) the furthest arclength reached this episode, m: the closest point is sought from
    # TaskConfig.path_search_behind_m behind it to path_search_ahead_m ahead.
    furthest_arclength_m: object
    step_count: object  # (N,) int32 steps taken in this episode
    speed_limit_mps: object  # (N,) v_max of this episode


class TaskContext(NamedTuple):
    """The fixed world of the task: tracks, obstacles, sensor and drone size (arrays only)."""

    bank: TrackBank
    sdf_values: object  # (nx, ny, nz) signed distance grid, m
    sdf_origin_m: object  # (3,) centre of voxel [0, 0, 0]
    sdf_spacing_m: object  # () voxel edge
    ray_directions_body: object  # (144, 3) depth ray directions, row-major 12 x 12 grid
    collision_radius_m: object  # () radius of the drone's collision sphere
    bounds_lo_m: object  # (3,) lower corner of the flight box
    bounds_hi_m: object  # (3,) upper corner of the flight box
    # Per-track obstacles (mjquad.task.obstacles.TrunkSet, or mjquad.task.mixed_obstacles.
    # ObstacleSet) where every track has its own (the procedural worlds); None: the scene's
    # obstacles, the same for every track, in the grid.
    trunks: object = None


def context_as(context: TaskContext, xp) -> TaskContext:
    """The same context with every array converted by xp.asarray (e.g. for jax.numpy)."""
    from mjquad.task.tracks import bank_as

    arrays = {name: xp.asarray(value) for name, value in context._asdict().items()
              if name not in ("bank", "trunks")}
    trunks = None if context.trunks is None else trunk_set_as(context.trunks, xp)
    return TaskContext(bank=bank_as(context.bank, xp), trunks=trunks, **arrays)


class StepResult(NamedTuple):
    state: TaskState
    observation: object  # (N, obs size)
    reward: object  # (N,)
    terms: dict  # unscaled r_* by REWARD_TERMS, each (N,)
    scaled_terms: dict  # c_* r_* by REWARD_TERMS, each (N,); they sum to reward
    termination: Termination
    checkpoints: CheckpointStore
    info: dict  # further per-environment diagnostics, each (N,)


def context_sdf(context: TaskContext, track_id, points, xp=np, compiled: bool = True):
    """Signed distance (m) to the obstacles of each environment's track at points (N, ..., 3):
    the scene's grid, or the track's own trunks (context.trunks). track_id: (N,) int.
    compiled: with NumPy, the compiled lookups of the grid or the per-track obstacles (the same
    numbers)."""
    fast = xp is np and compiled and _is_float64(points)
    if isinstance(context.trunks, ObstacleSet):
        if fast:
            return obstacles_sdf_compiled(context.trunks, track_id, points)
        return obstacles_sdf(context.trunks, track_id, points, xp)
    if context.trunks is not None:
        if fast:
            return trunks_sdf_compiled(context.trunks, track_id, points)
        return trunks_sdf(context.trunks, track_id, points, xp)
    return sdf_value(context.sdf_values, context.sdf_origin_m, context.sdf_spacing_m, points, xp,
                     compiled=compiled)


def _path_search_range(config: TaskConfig, bank: TrackBank, track_id, next_waypoint,
                       furthest_arclength_m, xp):
    """Arclengths (lo, hi), each (N,), between which the closest guiding-path point is sought:
    TaskConfig.path_search_behind_m behind to path_search_ahead_m ahead of the furthest one
    reached, and no further than the next waypoint not yet passed. Without that cap a flight
    that misses a hairpin's waypoint (racing_0's fifth) is measured on the way back 0.5 m away
    and is paid for the whole path without ever passing the rest of its waypoints in order.
    The furthest point reached never lies past the cap: checkpoint starts count the waypoints
    behind them as passed (tests/test_task_checkpoints.py), so the range always holds it."""
    hi = xp.minimum(furthest_arclength_m + config.path_search_ahead_m,
                    bank.progress_limit_m[track_id, next_waypoint])
    return furthest_arclength_m - config.path_search_behind_m, hi


def _guidance(config: TaskConfig, context: TaskContext, track_id, next_waypoint, position_m,
              velocity_mps, furthest_arclength_m, xp, nthread=1, compiled=True):
    """Closest guiding-path point in the search range (_path_search_range), ranked with the
    direction of flight where TaskConfig.path_direction_weight_m > 0, and the furthest visible
    one, for each environment."""
    search = _path_search_range(config, context.bank, track_id, next_waypoint,
                                furthest_arclength_m, xp)
    weight = config.path_direction_weight_m
    fast = xp is np and compiled and _is_float64(position_m, context.bank.path.seg_vec)
    if fast:
        _, arclength_m, distance_m = closest_point_on_paths(context.bank.path, track_id,
                                                            position_m, search, velocity_mps,
                                                            weight)
    else:
        path = track_path(context.bank, track_id)  # (N, Pmax, ...)
        _, arclength_m, distance_m = closest_point_on_path(path, position_m, xp, search,
                                                           velocity_mps, weight)
    visible_m = None
    if fast:
        visible_m = _furthest_visible_point_compiled(config, context, track_id, position_m,
                                                     arclength_m, nthread)
    if visible_m is None:
        visible_m = furthest_visible_point(
            track_path(context.bank, track_id),
            position_m,
            arclength_m,
            lambda points: context_sdf(context, track_id, points, xp, compiled),
            visibility_clearance_m(config, context),
            config.visible_point_step_m,
            config.visible_point_max_ahead_m,
            xp,
            los_step_m=config.visible_point_los_step_m,
        )
    return arclength_m, distance_m, visible_m


def _furthest_visible_point_compiled(config: TaskConfig, context: TaskContext, track_id,
                                     position_m, arclength_m, nthread: int):
    """furthest_visible_point for NumPy arrays through the compiled line-of-sight walk, which
    stops at the first blocked line (the array version samples every line): the same point bit
    for bit, through the scene's grid or past the tracks' own obstacles (context.trunks).
    None where the grid's walk does not apply (see furthest_visible_point_compiled)."""
    step_m, max_ahead_m = config.visible_point_step_m, config.visible_point_max_ahead_m
    # The target and line sample counts as samples_ahead and furthest_visible_point fix them.
    num_targets = int(math.ceil(max_ahead_m / step_m)) + 1
    los_samples = int(math.ceil(max_ahead_m / (config.visible_point_los_step_m or step_m))) + 1
    if context.trunks is not None:
        walk = (obstacles_furthest_visible_point if isinstance(context.trunks, ObstacleSet)
                else trunks_furthest_visible_point)
        return walk(context.trunks, context.bank.path, track_id, position_m, arclength_m,
                    float(visibility_clearance_m(config, context)), step_m, num_targets,
                    los_samples, nthread)
    return furthest_visible_point_compiled(
        context.sdf_values, context.sdf_origin_m, context.sdf_spacing_m, context.bank.path,
        track_id, position_m, arclength_m, visibility_clearance_m(config, context), step_m,
        num_targets, los_samples, nthread)  # (N, 3)


def visibility_clearance_m(config: TaskConfig, context: TaskContext):
    """Clearance (m) the line of sight to the visible path point must keep from obstacles.

    The perception-aware task asks for a free line, with the sampling margin
    `visible_line_clearance_m`; the privileged baseline asks for a straight line that fits the
    whole drone (thesis §5.3): the collision radius on top of that margin.
    """
    if config.constrains_yaw:
        return config.visible_line_clearance_m
    return context.collision_radius_m + config.visible_line_clearance_m


def episode_collision_radius_m(config: TaskConfig, context: TaskContext):
    """Radius (m) of the sphere whose contact with an obstacle ends the episode: the
    platform's, or in training the curriculum's smaller or larger one
    (TaskConfig.training_collision_radius_m). Evaluation always flies the platform's."""
    if config.eval_mode or config.training_collision_radius_m is None:
        return context.collision_radius_m
    return config.training_collision_radius_m


def _next_waypoint_position(bank: TrackBank, track_id, next_waypoint, xp):
    """Position of each environment's next waypoint (the last one after success). (N, 3)."""
    index = xp.clip(next_waypoint, 0, bank.waypoint_count[track_id] - 1)  # (N,)
    return bank.waypoint_positions_m[track_id, index], index


def _is_float64(*arrays) -> bool:
    return all(isinstance(a, np.ndarray) and a.dtype == np.float64 for a in arrays)


def _observe(config: TaskConfig, context: TaskContext, physics: PhysicsState, rotation,
             next_waypoint_m, visible_m, depths_m, xp, compiled=True):
    """Observation and pooled depth directions (world frame) for the current state."""
    block_rays = observation_block_rays(config.observation)
    if xp is np and compiled and _is_float64(depths_m, rotation):
        pooled, _, directions_world = pool_depths_world(
            depths_m, block_rays, context.ray_directions_body, config.depth_max_range_m, rotation)
    else:
        pooled, directions_body = pool_depths(
            depths_m, context.ray_directions_body, config.depth_max_range_m, xp, block_rays)
        directions_world = xp.sum(rotation[..., None, :, :] * directions_body[..., None, :],
                                  axis=-1)
    observation = build_observation(
        config.observation, physics.position_m, rotation, physics.velocity_mps,
        next_waypoint_m, visible_m, pooled, xp)
    observation = xp.nan_to_num(observation, nan=0.0, posinf=0.0, neginf=0.0)
    return observation, pooled, directions_world


def begin_episodes(config: TaskConfig, context: TaskContext, start: EpisodeStart,
                   depths_m, speed_limit_mps, xp=np, *, nthread: int = 1, compiled: bool = True):
    """Task state and first observation of episodes starting at `start`.

    depths_m: (N, 144) ray distances at the start state (ignored without depth);
    speed_limit_mps: () or (N,) v_max for these episodes; nthread: threads of the compiled
    line-of-sight walk (NumPy only); compiled: False for the array expressions (NumPy only).
    Returns (TaskState, observation (N, obs size)).
    """
    physics = PhysicsState(start.position_m, start.quaternion, start.velocity_mps,
                           start.body_rates_radps, start.rotor_speeds_radps)
    rotation = rotation_matrix_from_quaternion(physics.quaternion, xp)
    arclength_m, _, visible_m = _guidance(config, context, start.track_id, start.next_waypoint,
                                          physics.position_m, physics.velocity_mps,
                                          start.arclength_m, xp, nthread, compiled)
    next_waypoint_m, _ = _next_waypoint_position(context.bank, start.track_id, start.next_waypoint,
                                                 xp)
    observation, _, _ = _observe(config, context, physics, rotation, next_waypoint_m, visible_m,
                                 depths_m, xp, compiled)
    num_envs = physics.position_m.shape[0]
    state = TaskState(
        track_id=start.track_id,
        next_waypoint=start.next_waypoint,
        prev_position_m=physics.position_m,
        prev_arclength_m=arclength_m,
        furthest_arclength_m=arclength_m,
        step_count=xp.zeros(num_envs, dtype=xp.int32),
        speed_limit_mps=xp.zeros(num_envs, dtype=arclength_m.dtype) + speed_limit_mps,
    )
    return state, observation


def task_step(config: TaskConfig, context: TaskContext, state: TaskState, physics: PhysicsState,
              depths_m, checkpoints: CheckpointStore, store_uniform, xp=np,
              physics_ok=None, *, nthread: int = 1, checkpoints_in_place: bool = False,
              compiled: bool = True) -> StepResult:
    """Advance the task by one control step after the backend's physics substeps.

    depths_m: (N, 144) ray distances (m, -1 for no hit) cast at the new state;
    checkpoints: the store, or None where it records nothing (starts then come from the
    initial hover states only, see TaskWorld.fixed_checkpoints);
    store_uniform: (N,) uniforms in [0, 1) for the checkpoint store draw;
    physics_ok: optional bool (N,), False where the engine reported a failure (treated as a
    non-finite state).
    nthread: threads of the compiled line-of-sight walk (NumPy only);
    checkpoints_in_place: write the checkpoint store's rows into the given arrays instead of a
    copy of them, for a caller that keeps only the returned store (NumPy only);
    compiled: False for the array expressions of the SDF and the visible-point search instead of
    their compiled versions (the same numbers; NumPy only).
    """
    bank = context.bank
    track_id = state.track_id
    rotation = rotation_matrix_from_quaternion(physics.quaternion, xp)  # (N, 3, 3)
    # Searching around the furthest arclength reached, not the last one, keeps the estimate
    # from sliding backwards step by step (along a hairpin's other leg, say).
    arclength_m, distance_m, visible_m = _guidance(config, context, track_id, state.next_waypoint,
                                                   physics.position_m, physics.velocity_mps,
                                                   state.furthest_arclength_m, xp, nthread,
                                                   compiled)

    # Waypoint passing (eq. 3.20), only while a waypoint is left.
    waypoint_m, waypoint_index = _next_waypoint_position(bank, track_id, state.next_waypoint, xp)
    crossed, crossing_distance_m = waypoint_crossing(
        state.prev_position_m, physics.position_m, waypoint_m,
        bank.waypoint_directions[track_id, waypoint_index], bank.waypoint_tolerances_m[
            track_id, waypoint_index], xp)
    remaining = state.next_waypoint < bank.waypoint_count[track_id]
    passed = crossed & remaining
    next_waypoint = state.next_waypoint + passed.astype(xp.int32)
    step_count = state.step_count + 1

    finite = state_is_finite(
        [physics.position_m, physics.quaternion, physics.velocity_mps, physics.body_rates_radps,
         physics.rotor_speeds_radps], xp)
    if physics_ok is not None:
        finite = finite & physics_ok
    termination = termination_flags(
        position_m=physics.position_m,
        sdf_at_position_m=context_sdf(context, track_id, physics.position_m, xp, compiled),
        collision_radius_m=episode_collision_radius_m(config, context),
        distance_to_path_m=distance_m,
        d_gp_max_m=config.d_gp_max_m,
        bounds_lo_m=context.bounds_lo_m,
        bounds_hi_m=context.bounds_hi_m,
        finite=finite,
        next_waypoint=next_waypoint,
        waypoint_count=bank.waypoint_count[track_id],
        step_count=step_count,
        max_episode_steps=config.max_episode_steps,
        xp=xp,
    )

    next_waypoint_m, _ = _next_waypoint_position(bank, track_id, next_waypoint, xp)
    observation, pooled, directions_world = _observe(
        config, context, physics, rotation, next_waypoint_m, visible_m, depths_m, xp, compiled)

    speed_mps = xp.linalg.norm(physics.velocity_mps, axis=-1)
    furthest_arclength_m = xp.maximum(state.furthest_arclength_m, arclength_m)
    terms = reward_terms(
        # New ground only, never negative (why: mjquad.task.reward's module docstring).
        progress_m=furthest_arclength_m - state.furthest_arclength_m,
        arclength_m=arclength_m,
        distance_to_path_m=distance_m,
        d_gp_max_m=config.d_gp_max_m,
        speed_mps=speed_mps,
        v_min_mps=config.v_min_mps,
        v_max_mps=state.speed_limit_mps,
        body_x_world=rotation[..., :, 0],
        visible_point_rel_m=visible_m - physics.position_m,
        waypoint_passed=passed,
        waypoint_distance_m=crossing_distance_m,
        waypoint_tolerance_m=bank.waypoint_tolerances_m[track_id, waypoint_index],
        body_rates_radps=physics.body_rates_radps,
        velocity_mps=physics.velocity_mps,
        pooled_depths_m=pooled,
        pooled_directions_world=directions_world,
        crashed=termination.crashed,
        non_finite=termination.non_finite,
        constrains_yaw=config.constrains_yaw,
        uses_depth=config.uses_depth,
        velocity_max_excess_mps=config.velocity_penalty_max_excess_mps,
        over_speed=config.over_speed,
        xp=xp,
    )
    reward, scaled = scale_terms(
        terms, config.reward, bank.path_length_m[track_id], state.step_count,
        config.reduced_penalty_steps, config.reduced_penalty_factor, xp)

    checkpoint_index = passed_checkpoint(bank, track_id, state.prev_arclength_m, arclength_m, xp)
    if checkpoints is not None:
        checkpoints = record_checkpoints(
            checkpoints, track_id, checkpoint_index, store_uniform,
            config.checkpoint_store_probability, xp.logical_not(termination.terminated),
            physics.position_m, physics.quaternion, physics.velocity_mps,
            physics.body_rates_radps, physics.rotor_speeds_radps, next_waypoint, xp,
            in_place=checkpoints_in_place)
        if checkpoints.failure_score is not None:  # failure-focused starts (checkpoints.py)
            ended = termination.terminated | termination.truncated
            failed = ended & xp.logical_not(termination.success)
            failed_index = xp.where(failed, failed_checkpoint(
                bank, track_id, furthest_arclength_m, config.checkpoint_failure_lookback_m, xp), -1)
            checkpoints = checkpoints._replace(failure_score=record_failures(
                checkpoints.failure_score, track_id, ended, failed_index,
                config.checkpoint_failure_decay, xp, in_place=checkpoints_in_place))

    new_state = TaskState(
        track_id=track_id,
        next_waypoint=next_waypoint,
        prev_position_m=physics.position_m,
        prev_arclength_m=arclength_m,
        furthest_arclength_m=furthest_arclength_m,
        step_count=step_count,
        speed_limit_mps=state.speed_limit_mps,
    )
    info = {
        "arclength_m": arclength_m,
        "distance_to_path_m": distance_m,
        "speed_mps": speed_mps,
        "waypoint_passed": passed,
        "waypoints_passed": next_waypoint,
        "checkpoint_passed": checkpoint_index,
    }
    return StepResult(new_state, observation, reward, terms, scaled, termination, checkpoints,
                      info)


# Values of StepResult.info that both backends report per step besides the reward terms and the
# end reasons (the CPU env's infos, the MJX state's metrics).
STEP_METRICS = ("speed_mps", "waypoints_passed", "waypoint_passed", "arclength_m",
                "distance_to_path_m")


def step_metric_names() -> tuple:
    """Names of step_metrics' entries, in order."""
    return (tuple(f"reward/{name}" for name in REWARD_TERMS) + END_REASONS + STEP_METRICS)


def step_metrics(result: StepResult) -> dict:
    """The per-step values both backends report, one array (N,) each: the scaled reward terms
    ("reward/<term>"), the end-reason flags (termination.END_REASONS) and STEP_METRICS."""
    metrics = {f"reward/{name}": result.scaled_terms[name] for name in REWARD_TERMS}
    metrics.update({name: getattr(result.termination, name) for name in END_REASONS})
    metrics.update({name: result.info[name] for name in STEP_METRICS})
    return metrics


__all__ = [
    "PhysicsState",
    "TaskState",
    "TaskContext",
    "StepResult",
    "context_as",
    "begin_episodes",
    "task_step",
    "step_metrics",
    "step_metric_names",
    "STEP_METRICS",
    "visibility_clearance_m",
    "REWARD_TERMS",
]
