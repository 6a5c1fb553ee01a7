"""The task on MJX: a functional environment, `reset(rng) -> MjxState`, `step(state, action) ->
MjxState`, for ONE environment; callers jit and vmap it (train/jax_ppo.py does).

The backend owns only physics stepping and ray casting; observation, reward, termination and
checkpoints are mjquad.task.step run with xp=jax.numpy on a batch of one environment, in the same
order of operations as the CPU backend (mjquad.backends.mujoco_cpu):

  action a (4,) --clip--> CTBR command [f_T N, omega rad/s] (controller.normalized_to_ctbr)
  -> `physics_substeps` substeps of the JAX twin of the CTBR plugin (quad.twin.make_mjx_substep:
     controller output as motor ctrl, drag as xfrc_applied, one RK4 mjx.step each)
  -> the 144 depth rays cast once from the body origin (the drone body excluded): by
     mjquad.backends.mjx_rays (analytic, the nearest geoms only) for planes, spheres, capsules
     and boxes and mjquad.backends.mesh_rays (the nearest clusters of triangles) for meshes, the
     nearest hit of both; with other geom types by mjx.ray against every geom (a warning says
     so); in a world with per-track trunks (MjQuad-ForestRandom-v0) by
     mjquad.backends.trunk_rays against the current track's trunks, in a world with per-track
     obstacles of any pose (MjQuad-MixedRandom) by mjquad.backends.obstacle_rays
  -> task_step -> auto-reset of a finished episode in the same step.

The auto-reset casts no rays: under vmap every environment would pay for them at every step.
The first observation's depth is looked up instead, from the track start (cast once) or from the
pooled depth stored beside each checkpoint state (mjquad.backends.mjx_start_depths).

The model is built with backend="mjx" (plain motors, no plugin) and sensors and contacts
disabled: the camera rangefinder would otherwise run at every substep, and collisions come from
the SDF. Obstacles are static world geoms, so the rays read their poses from one forward pass at
construction (`_scene_data`) instead of from the stepped data, and the simulation steps a model
of the drone alone (`physics_model`, `physics_index` its addresses; world_model's drone_only, as
on the CPU backend): the same dynamics without carrying and recomputing the obstacles' poses.

Bad actions: an action holding NaN or inf does not raise (a jitted step cannot). The step runs
with a zero action instead and the episode terminates as a non-finite state (collision reward,
every other term zero, termination flag `non_finite`); `metrics["nonfinite_action"]` and
`info["nonfinite_action"]` are 1.0 on that step. Out-of-range actions are clipped to [-1, 1].

Randomness: `state.rng` is split once per step into the checkpoint-store draw and the draw of a
possible reset (track, checkpoint start, drag), so a trajectory is a function of the reset key
and the actions only.

`MjxVectorEnv` batches the functional env (jit(vmap(step))) behind NumPy in/out with the
Gymnasium SAME_STEP autoreset convention; `make_sb3_vec_env` puts it behind Stable-Baselines3's
VecEnv (mjquad.backends.sb3_vec.SB3VecEnvAdapter).

IDs (`make_env(env_id_or_spec, track=..., tracks=..., config=..., **task_overrides)`): the env
specs of mjquad.world.specs, the same as the Gymnasium IDs (mjquad.envs holds their version
history).
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from gymnasium import spaces
from mujoco import mjx

from mjquad.quad.controller import normalized_to_ctbr
from mjquad.quad.model import quad_index
from mjquad.backends.mjx_rays import (
    RayScene,
    build_ray_scene,
    cast_rays,
    scene_max_candidates,
    unsupported_geom_types,
)
from mjquad.backends.mesh_rays import (
    MESH,
    MeshRayScene,
    build_mesh_ray_scene,
    cast_mesh_rays,
    mesh_geoms,
    merge_casts,
)
from mjquad.backends.obstacle_rays import BOX_CANDIDATES, CAPSULE_CANDIDATES, cast_obstacle_rays
from mjquad.backends.trunk_rays import cast_trunk_rays
from mjquad.backends.mjx_start_depths import (
    expand_pooled,
    record_checkpoint_depths,
    start_depths,
)
from mjquad.quad.twin import make_mjx_substep
from mjquad.task.checkpoints import (
    CheckpointStore,
    ResetUniforms,
    initial_checkpoint_store,
    sample_episode_starts,
)
from mjquad.task.config import TaskConfig
from mjquad.task.curriculum import speed_limit_mps
from mjquad.task.mixed_obstacles import ObstacleSet
from mjquad.task.observation import (
    NUM_RAYS,
    observation_block_rays,
    observation_size,
    pool_depths,
    rotation_matrix_from_quaternion,
    yaw_quaternion,
)
from mjquad.task.dynamics_randomization import NUM_UNIFORMS, draw_dynamics
from mjquad.task.latency import delayed_actions, initial_action_buffer
from mjquad.task.sensors import SensorDraws, sense
from mjquad.task.step import (PhysicsState, TaskState, begin_episodes, context_as,
                              step_metric_names, step_metrics, task_step)
from mjquad.world.specs import get_spec
from mjquad.world.task_world import TaskWorld, load_task_world, world_model

ACTION_SIZE = 4
# Culling of the depth cast (mjquad.backends.mjx_rays): geoms within ray range of the drone, and
# how many of them the culling dropped (> 0: depth may miss an obstacle; raise the scene's
# max_candidates). In mesh scenes they add the triangle clusters (of up to 32 triangles, see
# mjquad.backends.mesh_rays) to the primitive geoms. Both -1 on the mjx.ray path, 0 without depth.
DEPTH_METRICS = ("depth_geoms_in_range", "depth_geoms_culled")
# Trunks of the current track the rays test per step in the procedural forests. The most within
# the 10 m ray range was 28 at 2,000 points in each of 64 variants' flight volumes
# (tests/test_forest_random.py) and 30 over seeds 0..1023, so culling drops none there; a
# denser ForestDistribution needs more (metrics["depth_geoms_culled"] counts what is dropped).
TRUNK_CANDIDATES = 32


class MjxState(NamedTuple):
    """One environment's state. Public fields first; the task's own fields keep a leading batch
    axis of 1 because the task functions are batch-first."""

    obs: jax.Array  # (obs_size,) observation (of the new episode after an auto-reset)
    reward: jax.Array  # () float32
    terminated: jax.Array  # () float32, 1.0 on crash or success
    truncated: jax.Array  # () float32, 1.0 at the time limit without termination
    metrics: dict  # name -> () float32: "reward/<term>" (scaled, sum = reward), flags, speed, ...
    info: dict  # "terminal_obs" (obs_size,), "train_progress" (), "nonfinite_action" (), ...
    physics: mjx.Data  # the MJX simulation of the drone alone (state in qpos/qvel)
    rotor_speeds_radps: jax.Array  # (4,) motor state of the CTBR twin
    drag_coefficients: jax.Array  # (3,) N s/m of this episode
    task: TaskState  # fields (1, ...)
    checkpoints: CheckpointStore | None  # fields (1, T, C, ...); None: fixed (see MjxQuadEnv)
    checkpoint_depths_m: jax.Array | None  # (1, T, C, B) pooled depth of each stored checkpoint
    rng: jax.Array  # PRNG key


def build_mjx_model(world: TaskWorld) -> mujoco.MjModel:
    """The scene with the quadrotor for MJX (plain motors), sensors and contacts off."""
    return world_model(world, "mjx")


class MjxQuadEnv:
    """Perception-aware quadrotor flight on one track set, one environment on MJX (functional).

    tracks: track names or .yaml paths of one scene; config: TaskConfig (default: the thesis's);
    platform: mjquad.quad.params.Platform (default models/platform.yaml); max_ray_candidates:
    geoms of each type the depth rays test per step (mjx_rays culling), "scene" for the scene's
    measured choice (mjx_rays.scene_max_candidates), None for all; world: a TaskWorld to fly
    instead of loading `tracks` (config and platform are then the world's).

    A world with per-track trunks (the procedural forests, mjquad.world.forest_random) casts its
    rays with mjquad.backends.trunk_rays against the current track's trunks (the nearest
    TRUNK_CANDIDATES of them) and keeps no checkpoint store in the state: episodes start from
    the track start or from the initial hover states, shared by all environments
    (TaskWorld.fixed_checkpoints). Its `checkpoints` and `checkpoint_depths_m` are None.
    """

    action_size = ACTION_SIZE

    def __init__(self, tracks: Sequence[str], config: TaskConfig | None = None, platform=None,
                 max_ray_candidates: int | None | str = "scene", world: TaskWorld | None = None):
        self.world = world if world is not None else load_task_world(tracks, config, platform)
        self.config: TaskConfig = self.world.config
        self.platform = self.world.platform
        self.observation_size = observation_size(self.config.observation)
        self._block_rays = observation_block_rays(self.config.observation)  # (B, K)
        self.model = build_mjx_model(self.world)
        self.index = quad_index(self.model)
        self.mjx_model = mjx.put_model(self.model)
        # One CPU forward pass places the static geoms for the rays.
        forward = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, forward)
        self._scene_data = mjx.put_data(self.model, forward)
        # The simulation steps the drone alone: the static geoms change nothing in its dynamics
        # (contacts are off), but the full model would carry their poses in every environment's
        # state (7 of its 10 kB in the forest) and recompute them in every RK4 stage.
        self.physics_model = world_model(self.world, "mjx", drone_only=True)
        self.physics_index = quad_index(self.physics_model)
        self._mjx_physics_model = mjx.put_model(self.physics_model)
        physics_forward = mujoco.MjData(self.physics_model)
        mujoco.mj_forward(self.physics_model, physics_forward)
        self._physics_start = mjx.put_data(self.physics_model, physics_forward)
        self._fixed_checkpoints = self.world.fixed_checkpoints
        self._ray_scene = (None if self.world.context.trunks is not None
                           else self._build_ray_scene(forward, max_ray_candidates))
        self._mesh_scene = (None if self._ray_scene is None
                            else self._build_mesh_scene(forward))
        self._substep = make_mjx_substep(self.physics_model, self.platform)
        self._context = context_as(self.world.context, jnp)  # every array on the JAX device
        self._trunks = self._context.trunks  # None: the scene's static obstacles
        self._enabled_tracks = jnp.asarray(self.world.enabled_tracks)
        self._drag_low = jnp.asarray(self.world.drag_low)
        self._drag_high = jnp.asarray(self.world.drag_high)
        self._initial_store = initial_checkpoint_store(
            self.world.bank, 1, self.world.hover_rotor_speed_radps, xp=jnp,
            keep_failures=self.config.checkpoint_failure_focus > 0)
        self._track_start_depths, self._initial_checkpoint_depths = self._known_start_depths()
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.observation_size,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32)

    @property
    def track_names(self) -> tuple:
        return self.world.track_names

    @property
    def num_variants(self) -> int:
        """Variants `reset(..., variant=v)` can pin an environment to: one per track of the bank
        (trainers of several independent runs give run v the variant v)."""
        return len(self.world.track_names)

    @property
    def variant_names(self) -> tuple:
        return self.world.track_names

    @property
    def platform_params(self) -> dict:
        """The platform parameters as a plain dict (stored with trained policies)."""
        return dataclasses.asdict(self.platform)

    def _build_ray_scene(self, data: mujoco.MjData, max_candidates) -> RayScene | None:
        """The static geoms for mjx_rays (poses from `data`, after mj_forward), or None (mjx.ray
        path) for other geom types."""
        missing = unsupported_geom_types(self.model, self.index.body_id, skip_types=(MESH,))
        if missing:
            warnings.warn(f"scene {self.world.scene.name} has hittable geoms of types {missing}, "
                          "which neither mjx_rays nor mesh_rays casts: depth rays fall back to "
                          "mjx.ray against every geom (slow)", stacklevel=3)
            return None
        if max_candidates == "scene":
            max_candidates = scene_max_candidates(self.world.scene.name)
        return build_ray_scene(self.model, data, self.index.body_id,
                               self.config.depth_max_range_m, max_candidates,
                               skip_types=(MESH,))

    def _build_mesh_scene(self, data: mujoco.MjData) -> MeshRayScene | None:
        """The triangle clusters of the scene's mesh geoms for mesh_rays, or None without any."""
        if mesh_geoms(self.model, self.index.body_id).size == 0:
            return None
        return build_mesh_ray_scene(self.model, data, self.index.body_id,
                                    self.config.depth_max_range_m)

    @property
    def depth_caster(self) -> str:
        """Which path casts the depth rays: "obstacle_rays", "trunk_rays", "mjx_rays",
        "mjx_rays+mesh_rays" (primitives and mesh triangles) or "mjx.ray"."""
        if isinstance(self._trunks, ObstacleSet):
            return "obstacle_rays"
        if self._trunks is not None:
            return "trunk_rays"
        if self._ray_scene is None:
            return "mjx.ray"
        return "mjx_rays" if self._mesh_scene is None else "mjx_rays+mesh_rays"

    # ----- physics: the backend's own part -----
    def _write_start(self, position_m, quaternion, velocity_mps, body_rates_radps) -> mjx.Data:
        """Fresh simulation data holding the start state (each argument without batch axis)."""
        data, index = self._physics_start, self.physics_index
        qpos = data.qpos.at[index.qpos_slice].set(jnp.concatenate([position_m, quaternion]))
        qvel = data.qvel.at[index.qvel_slice].set(
            jnp.concatenate([velocity_mps, body_rates_radps]))
        return data.replace(qpos=qpos, qvel=qvel)

    def _run_substeps(self, data: mjx.Data, command, rotor_speeds, drag, dynamics=None):
        """`physics_substeps` twin substeps with the CTBR command (4,) held; dynamics (7,): the
        episode's true dynamics (None: nominal)."""
        def substep(_, carry):
            data, rotor_speeds = carry
            return self._substep(self._mjx_physics_model, data, command, rotor_speeds, drag,
                                 dynamics)

        return jax.lax.fori_loop(0, self.config.physics_substeps, substep, (data, rotor_speeds))

    def _read(self, data: mjx.Data, rotor_speeds) -> PhysicsState:
        """The drone's state with a batch axis of 1."""
        qpos = data.qpos[self.physics_index.qpos_slice]
        qvel = data.qvel[self.physics_index.qvel_slice]
        return PhysicsState(qpos[None, 0:3], qpos[None, 3:7], qvel[None, 0:3], qvel[None, 3:6],
                            rotor_speeds[None, :])

    def cast_depths(self, position_m, quaternion, track_id=0):
        """(144,) ray distances (m, -1 for no hit) from the body origin at position_m (3,) with
        attitude quaternion (4,); all misses (no ray cast) when the observation has no depth.
        On the mjx_rays and trunk_rays paths hits beyond depth_max_range_m read -1 as well (on
        the mjx.ray path they keep their distance; the pooling clips both to the range alike).
        track_id: () int, the track whose own trunks the rays see (per-track obstacles only)."""
        depths, _ = self.cast_depths_counted(position_m, quaternion, track_id)
        return depths

    def cast_depths_counted(self, position_m, quaternion, track_id=0):
        """As cast_depths, with the culling counts {DEPTH_METRICS name: () float32}."""
        if not self.config.uses_depth:
            zero = jnp.zeros((), jnp.float32)
            return jnp.full((NUM_RAYS,), -1.0), {name: zero for name in DEPTH_METRICS}
        rotation = rotation_matrix_from_quaternion(quaternion, jnp)  # (3, 3)
        directions = self._context.ray_directions_body @ rotation.T  # (144, 3) world
        if isinstance(self._trunks, ObstacleSet):
            depths, in_range, culled = cast_obstacle_rays(
                self._trunks, jnp.asarray(track_id)[None], position_m[None], directions[None],
                self.config.depth_max_range_m, jnp, (CAPSULE_CANDIDATES, BOX_CANDIDATES))
            return depths[0], {"depth_geoms_in_range": in_range[0].astype(jnp.float32),
                               "depth_geoms_culled": culled[0].astype(jnp.float32)}
        if self._trunks is not None:
            depths, in_range, culled = cast_trunk_rays(
                self._trunks, jnp.asarray(track_id)[None], position_m[None], directions[None],
                self.config.depth_max_range_m, jnp, TRUNK_CANDIDATES)
            return depths[0], {"depth_geoms_in_range": in_range[0].astype(jnp.float32),
                               "depth_geoms_culled": culled[0].astype(jnp.float32)}
        if self._ray_scene is not None:
            cast = cast_rays(self._ray_scene, position_m, directions)
            if self._mesh_scene is not None:
                cast = merge_casts(cast, cast_mesh_rays(self._mesh_scene, position_m, directions))
            return cast.distance_m, {
                "depth_geoms_in_range": cast.in_range.astype(jnp.float32),
                "depth_geoms_culled": cast.culled_in_range.astype(jnp.float32)}

        def cast(direction):
            distance, _ = mjx.ray(self.mjx_model, self._scene_data, position_m, direction,
                                  bodyexclude=self.index.body_id)
            return distance

        not_counted = jnp.full((), -1.0, jnp.float32)
        return jax.vmap(cast)(directions), {name: not_counted for name in DEPTH_METRICS}

    def _depths(self, physics: PhysicsState, track_id):
        """(1, 144) ray distances at the drone's state (batch of one) on track track_id (1,),
        and the culling counts."""
        depths, counts = self.cast_depths_counted(physics.position_m[0], physics.quaternion[0],
                                                  track_id[0])
        return depths[None, :], counts

    def pooled_depths(self, depths_m):
        """(..., B) min-pooled depths of (..., 144) ray distances, as the observation has them."""
        pooled, _ = pool_depths(depths_m, self._context.ray_directions_body,
                                self.config.depth_max_range_m, jnp, self._block_rays)
        return pooled

    def _known_start_depths(self):
        """Pooled depths (T, B) at the track starts and (1, T, C, B) at the initial checkpoint
        hover states, cast once (see mjx_start_depths)."""
        bank = self._context.bank
        cast = jax.jit(jax.vmap(self.cast_depths))
        tracks = jnp.arange(bank.start_yaw_rad.shape[0])
        track_starts = self.pooled_depths(cast(bank.start_position_m,
                                               yaw_quaternion(bank.start_yaw_rad, jnp), tracks))
        store = self._initial_store
        lead = store.position_m.shape[:-1]  # (1, T, C)
        hover_tracks = jnp.broadcast_to(tracks[None, :, None], lead).reshape(-1)
        hover = cast(store.position_m.reshape(-1, 3), store.quaternion.reshape(-1, 4),
                     hover_tracks)
        return track_starts, self.pooled_depths(hover).reshape(lead + (-1,))

    # ----- episodes -----
    def _start_episode(self, rng, checkpoints: CheckpointStore, checkpoint_depths_m,
                       train_progress, track_mask):
        """Draw an episode start on one of the tracks of track_mask (T,) bool; returns (physics
        data, rotor speeds (4,), drag (3,), TaskState,
        observation (obs_size,), from_checkpoint ()). Casts no ray: the start's depth is looked
        up (mjx_start_depths)."""
        track_key, flag_key, checkpoint_key, drag_key = jax.random.split(rng, 4)
        uniforms = ResetUniforms(
            track=jax.random.uniform(track_key, (1,)),
            from_checkpoint=jax.random.uniform(flag_key, (1,)),
            checkpoint=jax.random.uniform(checkpoint_key, (1,)),
            drag=jax.random.uniform(drag_key, (1, 3)),
        )
        world = self.world
        start = sample_episode_starts(self._context.bank, checkpoints, uniforms,
                                      track_mask, self.config.reset_probability,
                                      world.hover_rotor_speed_radps, self._drag_low,
                                      self._drag_high, xp=jnp,
                                      failure_focus=self.config.checkpoint_failure_focus)
        pooled = start_depths(self._track_start_depths, checkpoint_depths_m, start.track_id,
                              start.checkpoint, start.from_checkpoint)  # (1, B)
        task, observation = begin_episodes(self.config, self._context, start,
                                           expand_pooled(pooled),
                                           speed_limit_mps(self.config.speed_limit_schedule,
                                                           train_progress, xp=jnp), xp=jnp)
        data = self._write_start(start.position_m[0], start.quaternion[0], start.velocity_mps[0],
                                 start.body_rates_radps[0])
        return (data, start.rotor_speeds_radps[0], start.drag_coefficients[0], task,
                observation[0], start.from_checkpoint[0])

    def _sense(self, key, observation, depths_m, held_depths_m, step_count):
        """Observation (1, obs) through the sensor models (mjquad.task.sensors), with the
        random numbers drawn from `key`; returns (observation, held depth image (1, B))."""
        keys = jax.random.split(key, 4)
        draws = SensorDraws(jax.random.normal(keys[0], (1, NUM_RAYS)),
                            jax.random.uniform(keys[1], (1, NUM_RAYS)),
                            jax.random.normal(keys[2], (1, 3)), jax.random.normal(keys[3], (1, 3)))
        return sense(self.config, observation, depths_m, held_depths_m, step_count, draws,
                     self._context.ray_directions_body, jnp)

    def _sense_start(self, key, observation):
        """A new episode's first observation (obs,) through the sensor models: its true depth
        is the pooled image in the observation (starts cast no rays, see mjx_start_depths)."""
        depths = jnp.full((1, NUM_RAYS), -1.0)
        if self.config.uses_depth:
            depths = expand_pooled(observation[None, 18:18 + self._block_rays.shape[0]])
        sensed, held = self._sense(key, observation[None], depths,
                                   jnp.zeros((1, self._block_rays.shape[0])),
                                   jnp.zeros((1,), jnp.int32))
        return sensed[0], held

    def _start_latency(self, key) -> dict:
        """info entries of a new episode's control latency (mjquad.task.latency): the hover
        action buffer (max + 1, 4) and the delay () int32 drawn from `key`."""
        max_steps = self.config.control_latency_max_steps
        return {"action_buffer": initial_action_buffer(self.platform, max_steps, 1, jnp)[0]
                .astype(jnp.float32),
                "latency_steps": jax.random.randint(key, (), 0, max_steps + 1, jnp.int32)}

    def _start_dynamics(self, key):
        """A new episode's true dynamics (7,) drawn from `key` (mjquad.task.dynamics_randomization)."""
        uniforms = jax.random.uniform(key, (1, NUM_UNIFORMS))
        return draw_dynamics(self.config, uniforms, jnp)[0].astype(jnp.float32)

    def initial_training_progress(self) -> float:
        """Training progress the speed limit starts from (TaskConfig.start_training_progress)."""
        return self.config.start_training_progress

    def reset(self, rng, train_progress=None, variant=None) -> MjxState:
        """A new environment with its checkpoint store in the initial hover states.

        train_progress: () fraction of training done, which sets v_max of the first episode
        (default: the config's training_progress, 1 in evaluation); it stays in
        info["train_progress"] for the episodes that auto-reset later, and trainers overwrite it.
        variant: () int, a track index of the bank that this environment then flies in every
        episode (info["track_mask"]); default: each episode samples the enabled tracks.
        """
        rng, start_key = jax.random.split(rng)
        if train_progress is None:
            train_progress = self.initial_training_progress()
        progress = jnp.asarray(train_progress, dtype=jnp.float32)
        if variant is None:
            track_mask = self._enabled_tracks
        else:
            track_mask = jnp.arange(self.num_variants) == variant
        data, rotor_speeds, drag, task, obs, from_checkpoint = self._start_episode(
            start_key, self._initial_store, self._initial_checkpoint_depths, progress, track_mask)
        held_depths = None
        if self.config.has_sensor_models:  # static: the default task draws nothing more
            rng, sensor_key = jax.random.split(rng)
            obs, held_depths = self._sense_start(sensor_key, obs)
        zero = jnp.zeros((), jnp.float32)
        metrics = {name: zero for name in step_metric_names() + DEPTH_METRICS}
        metrics["nonfinite_action"] = zero
        info = {
            "terminal_obs": obs,
            "train_progress": progress,
            "nonfinite_action": zero,
            "from_checkpoint": from_checkpoint.astype(jnp.float32),
            "track_id": task.track_id[0],
            "speed_limit_mps": task.speed_limit_mps[0].astype(jnp.float32),
            "track_mask": track_mask,
        }
        if held_depths is not None:
            info["held_depths_m"] = held_depths  # (1, B) depth image the sensor models hold
        if self.config.control_latency_max_steps > 0:  # static, as above
            rng, latency_key = jax.random.split(rng)
            info.update(self._start_latency(latency_key))
        if self.config.randomizes_dynamics:  # static, as above
            rng, dynamics_key = jax.random.split(rng)
            info["dynamics"] = self._start_dynamics(dynamics_key)  # (7,)
        state = MjxState(obs=obs, reward=zero, terminated=zero, truncated=zero, metrics=metrics,
                         info=info, physics=data, rotor_speeds_radps=rotor_speeds,
                         drag_coefficients=drag, task=task,
                         checkpoints=None if self._fixed_checkpoints else self._initial_store,
                         checkpoint_depths_m=(None if self._fixed_checkpoints
                                              else self._initial_checkpoint_depths), rng=rng)
        # Python floats in the task functions give weakly typed arrays; step returns strong
        # ones, and a mismatch would make jit compile step twice.
        return jax.tree.map(lambda leaf: jnp.asarray(leaf, dtype=leaf.dtype), state)

    def step(self, state: MjxState, action) -> MjxState:
        """One control step; a finished episode is replaced by a new one in the same step
        (`obs` is then the new episode's first observation, `info["terminal_obs"]` the last)."""
        action = jnp.asarray(action, dtype=jnp.float32)
        finite_action = jnp.all(jnp.isfinite(action))
        action = jnp.where(finite_action, action, 0.0)
        latency = self.config.control_latency_max_steps > 0  # static
        if latency:
            applied, action_buffer = delayed_actions(
                state.info["action_buffer"][None], action[None],
                state.info["latency_steps"][None], jnp)
            action = applied[0]
        command = normalized_to_ctbr(action, self.platform, jnp)  # clips to [-1, 1] first
        data, rotor_speeds = self._run_substeps(state.physics, command, state.rotor_speeds_radps,
                                                state.drag_coefficients,
                                                state.info.get("dynamics"))
        physics = self._read(data, rotor_speeds)
        depths, depth_counts = self._depths(physics, state.task.track_id)
        rng, store_key, reset_key = jax.random.split(state.rng, 3)
        store_uniform = jax.random.uniform(store_key, (1,))
        result = task_step(self.config, self._context, state.task, physics, depths,
                           state.checkpoints, store_uniform, xp=jnp,
                           physics_ok=finite_action[None])
        termination = result.termination
        terminated = termination.terminated[0]
        truncated = termination.truncated[0]
        done = terminated | truncated
        if self._fixed_checkpoints:
            checkpoint_depths = None
            start_store, start_depths_m = self._initial_store, self._initial_checkpoint_depths
        else:
            checkpoint_depths = record_checkpoint_depths(
                state.checkpoint_depths_m, state.task.track_id, result.info["checkpoint_passed"],
                store_uniform, self.config.checkpoint_store_probability,
                jnp.logical_not(termination.terminated), self.pooled_depths(depths))
            start_store, start_depths_m = result.checkpoints, checkpoint_depths

        progress = state.info["train_progress"]
        new_data, new_rotor, new_drag, new_task, new_obs, new_from_checkpoint = (
            self._start_episode(reset_key, start_store, start_depths_m, progress,
                                state.info["track_mask"]))

        def pick(new, old):
            return jax.tree.map(lambda a, b: jnp.where(done, a, b), new, old)

        observation = result.observation
        if self.config.has_sensor_models:  # static: the default task draws nothing more
            rng, sensor_key, start_sensor_key = jax.random.split(rng, 3)
            observation, held = self._sense(sensor_key, observation, depths,
                                            state.info["held_depths_m"], result.state.step_count)
            new_obs, new_held = self._sense_start(start_sensor_key, new_obs)
            result = result._replace(observation=observation)
        obs = pick(new_obs, result.observation[0])
        task = pick(new_task, result.state)
        nonfinite = jnp.logical_not(finite_action).astype(jnp.float32)
        metrics = {name: value[0].astype(jnp.float32)
                   for name, value in step_metrics(result).items()}
        metrics["nonfinite_action"] = nonfinite
        metrics.update(depth_counts)
        info = dict(state.info)
        info.update(
            terminal_obs=result.observation[0],
            nonfinite_action=nonfinite,
            from_checkpoint=jnp.where(done, new_from_checkpoint.astype(jnp.float32),
                                      state.info["from_checkpoint"]),
            track_id=task.track_id[0],
            speed_limit_mps=task.speed_limit_mps[0].astype(jnp.float32),
        )
        if self.config.has_sensor_models:
            info["held_depths_m"] = pick(new_held, held)
        if latency:
            rng, latency_key = jax.random.split(rng)
            new_latency = self._start_latency(latency_key)
            info["action_buffer"] = pick(new_latency["action_buffer"], action_buffer[0])
            info["latency_steps"] = pick(new_latency["latency_steps"], state.info["latency_steps"])
        if self.config.randomizes_dynamics:
            rng, dynamics_key = jax.random.split(rng)
            info["dynamics"] = pick(self._start_dynamics(dynamics_key), state.info["dynamics"])
        return MjxState(
            obs=obs,
            reward=result.reward[0].astype(jnp.float32),
            terminated=terminated.astype(jnp.float32),
            truncated=truncated.astype(jnp.float32),
            metrics=metrics,
            info=info,
            physics=pick(new_data, data),
            rotor_speeds_radps=pick(new_rotor, rotor_speeds),
            drag_coefficients=pick(new_drag, state.drag_coefficients),
            task=task,
            checkpoints=result.checkpoints,
            checkpoint_depths_m=checkpoint_depths,
            rng=rng,
        )


def make_env(env, track=None, tracks=None, config: TaskConfig | None = None, platform=None,
             num_variants: int | None = None, first_seed: int = 0, processes: int | None = None,
             waypoint_margin_m: float | None = None, **task_overrides) -> MjxQuadEnv:
    """The functional MJX env of an env spec or its ID (mjquad.world.specs), with the world
    keywords of mjquad.backends.mujoco_cpu.make_env (EnvSpec.world): `track` picks a track of
    the ID's scene (a name or a .yaml path), `tracks` several; other keywords override
    TaskConfig fields (e.g. eval_mode=True). A multi-track ID samples its train-enabled tracks
    per reset, or the eval-enabled ones with eval_mode=True; a procedural ID samples one of
    num_variants variants (seeds first_seed..; processes, waypoint_margin_m: see
    EnvSpec.world)."""
    world = get_spec(env).world(track, tracks, config, platform, num_variants, first_seed,
                                processes, waypoint_margin_m, **task_overrides)
    return MjxQuadEnv((), world=world)


class MjxVectorEnv:
    """N functional envs under jit(vmap(...)) with NumPy in and out, in the Gymnasium vector-env
    convention of MjQuadVectorEnv (SAME_STEP autoreset: `infos["final_obs"]` holds the last
    observation of each finished episode, `infos["_final_obs"]` the mask).

    infos (each (N,) NumPy): every metric of MjxState.metrics, "is_success", "track_id",
    "from_checkpoint", "speed_limit_mps".
    """

    def __init__(self, env: MjxQuadEnv, num_envs: int):
        self.env = env
        self.num_envs = int(num_envs)
        self.single_observation_space = env.observation_space
        self.single_action_space = env.action_space
        self.config = env.config
        self.platform_params = env.platform_params
        self.render_mode = None
        self._reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
        self._step = jax.jit(jax.vmap(env.step))
        self.state: MjxState | None = None
        self._training_progress = env.initial_training_progress()

    def set_training_progress(self, progress: float) -> None:
        """Fraction of training done, in [0, 1]: sets v_max of the episodes that start next."""
        self._training_progress = float(progress)
        if self.state is not None:
            info = dict(self.state.info)
            info["train_progress"] = jnp.full((self.num_envs,), self._training_progress,
                                              jnp.float32)
            self.state = self.state._replace(info=info)

    def reset(self, *, seed=None, options=None):
        """seed: an int (env i gets the key fold_in(PRNGKey(seed), i)), a list of N ints, or
        None (seed 0)."""
        if seed is None or isinstance(seed, (int, np.integer)):
            base = jax.random.PRNGKey(0 if seed is None else int(seed))
            keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(self.num_envs))
        else:
            seeds = [0 if s is None else int(s) for s in seed]
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset got {len(seeds)} seeds for {self.num_envs} envs")
            keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
        self.state = self._reset(keys, jnp.float32(self._training_progress))
        info = {"track_id": np.asarray(self.state.info["track_id"]),
                "from_checkpoint": np.asarray(self.state.info["from_checkpoint"]) > 0}
        return np.asarray(self.state.obs), info

    def step(self, actions):
        if self.state is None:
            raise RuntimeError("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float32).reshape(self.num_envs, ACTION_SIZE)
        self.state = self._step(self.state, jnp.asarray(actions))
        state = jax.device_get(self.state._replace(physics=None, checkpoints=None,
                                                   checkpoint_depths_m=None))
        terminated = state.terminated > 0
        truncated = state.truncated > 0
        infos = {name: np.asarray(value) for name, value in state.metrics.items()}
        infos["is_success"] = infos["success"] > 0
        for name in ("track_id", "speed_limit_mps"):
            infos[name] = np.asarray(state.info[name])
        infos["from_checkpoint"] = np.asarray(state.info["from_checkpoint"]) > 0
        done = terminated | truncated
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = np.asarray(state.info["terminal_obs"][i])
            infos["final_obs"] = final_obs
            infos["_final_obs"] = done.copy()
        return (np.asarray(state.obs), np.asarray(state.reward, dtype=np.float64), terminated,
                truncated, infos)

    def close(self) -> None:
        self.state = None


def make_vector_env(env_id: str, num_envs: int, **kwargs) -> MjxVectorEnv:
    """`num_envs` MJX envs of a Gymnasium ID behind NumPy (keywords as make_env)."""
    return MjxVectorEnv(make_env(env_id, **kwargs), num_envs)


def make_sb3_vec_env(env_id: str, n_envs: int, seed: int | None = None, **kwargs):
    """An SB3 VecEnv of `n_envs` MJX envs (terminal_observation, TimeLimit.truncated)."""
    from mjquad.backends.sb3_vec import SB3VecEnvAdapter

    venv = SB3VecEnvAdapter(make_vector_env(env_id, n_envs, **kwargs))
    if seed is not None:
        venv.seed(seed)
    return venv
