"""The task on the MuJoCo CPU engine: a Gymnasium `Env` and a batched `VectorEnv`.

The backend owns only physics stepping and ray casting; the task itself (observation, reward,
termination, checkpoints) is mjquad.task.step run with xp=numpy over a batch of environments.

Per control step: the policy action a in [-1, 1]^4 (clipped) is scaled to the CTBR command
[f_T N, omega rad/s] (mjquad.quad.controller.normalized_to_ctbr) and written to ctrl; MuJoCo runs
`physics_substeps` steps, each running the compiled CTBR plugin; then the 144 depth rays are cast
once from the body origin along the camera directions, excluding the drone's own geoms; then the
task step. Sensors are disabled in the model (the camera rangefinder would otherwise cast its rays
at every substep), and so are contacts (obstacles have none: collisions come from the SDF).

The rays go to mjquad.backends.static_rays (C; the obstacles' bounds computed once, MuJoCo's own
ray-geom functions): a distance within the depth range equals mj_ray's exactly, and a hit beyond
the range reads -1 like a miss (the task maps both to the range). In a world with per-track
obstacles (MjQuad-ForestRandom-v0: every track its own forest of trunks; MjQuad-MixedRandom:
obstacles of any pose) they go to mjquad.backends.procedural_rays (C) against each env's
current track, with the numbers of the NumPy references mjquad.backends.trunk_rays and
obstacle_rays. The backend imports no JAX.

`MjQuadEnv` steps one mujoco.MjData with mj_step. `MjQuadVectorEnv` steps N simulations of the
drone-only physics_model on a mujoco.batch.Batch thread pool (GIL released) with Batch.step,
casts their rays against the full scene over as many threads (GIL released as well), and resets
finished environments in the same step (Gymnasium's SAME_STEP autoreset: the last observation is
in infos["final_obs"], the last info in infos["final_info"]).

Randomness: environment i owns a NumPy Generator seeded with seed + i, which draws its resets and
checkpoint stores; environment i of a vector env seeded s therefore matches a single env seeded
s + i, action for action.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import gymnasium
import mujoco
import mujoco.batch
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mjquad.backends.cpu_library import cpu_library
from mjquad.backends.static_rays import StaticRayCaster
from mjquad.backends.procedural_rays import ObstacleRayCaster, TrunkRayCaster
from mjquad.backends.uniform_draws import UniformDraws
from mjquad.quad.controller import normalized_to_ctbr
from mjquad.quad.model import quad_index
from mjquad.task.checkpoints import (
    EpisodeStart,
    ResetUniforms,
    draw_reset_uniforms,
    initial_checkpoint_store,
    sample_episode_starts,
)
from mjquad.task.config import TaskConfig
from mjquad.task.dynamics_randomization import NUM_UNIFORMS, draw_dynamics, nominal_dynamics
from mjquad.task.latency import delayed_actions, initial_action_buffer
from mjquad.task.mixed_obstacles import ObstacleSet
from mjquad.task.obstacles import TrunkSet
from mjquad.task.observation import (
    observation_block_rays,
    observation_size,
    rotation_matrix_from_quaternion,
)
from mjquad.task.reward import REWARD_TERMS
from mjquad.task.sensors import depth_image, draw_sensor_noise, sense
from mjquad.task.step import PhysicsState, StepResult, begin_episodes, step_metrics, task_step
from mjquad.world.specs import get_spec
from mjquad.world.task_world import TaskWorld, load_task_world, world_model
from mjquad.viewer import LiveViewer, require_display

# MuJoCo warnings that mean the state blew up (MuJoCo then resets the simulation by itself).
_INSTABILITY_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
)
RENDER_CAMERAS = ("chase", "onboard")
RENDER_MODES = ("human", "rgb_array", "depth_array")


class ActionError(ValueError):
    """An action holds NaN or inf, or has the wrong shape."""


def check_actions(actions, num_envs: int) -> np.ndarray:
    """Actions as float64 (num_envs, 4); raises ActionError naming the env and the value."""
    actions = np.asarray(actions, dtype=np.float64)
    if actions.shape != (num_envs, 4):
        raise ActionError(f"actions must have shape ({num_envs}, 4) (or (4,) for one env), "
                          f"got {actions.shape}")
    bad = ~np.all(np.isfinite(actions), axis=-1)
    if bad.any():
        env = int(np.argmax(bad))
        raise ActionError(f"action of env {env} is not finite: {actions[env].tolist()}; "
                          "actions must be finite numbers in [-1, 1] (out-of-range are clipped)")
    return actions


def cpu_model(world: TaskWorld) -> mujoco.MjModel:
    """The scene with the quadrotor for the CPU engine, sensors and contacts off."""
    return world_model(world, "cpu")


def physics_model(world: TaskWorld) -> mujoco.MjModel:
    """cpu_model without the scene's static geoms, for stepping the drone only.

    With contacts off nothing in the dynamics reads an obstacle, yet mj_kinematics would place
    all of them at every RK4 stage (~1/3 of a control step in the forest); the rays read the
    obstacles from the full model instead. Joints, and so the state layout, stay as in cpu_model.
    """
    return world_model(world, "cpu", drone_only=True)


class _SinglePhysics:
    """One simulation on an MjData: mj_step for the substeps, the static ray caster for depth."""

    num_envs = 1
    nthread = 1

    def __init__(self, model: mujoco.MjModel, substeps: int, max_range_m: float):
        self.model = model
        self.data = mujoco.MjData(model)
        self.index = quad_index(model)
        self.substeps = substeps
        self.max_range_m = max_range_m
        mujoco.mj_forward(model, self.data)
        self.rays = StaticRayCaster(model, self.index.body_id, max_range_m, nthread=1)

    def write_start(self, ids, start: EpisodeStart) -> None:
        d, ix = self.data, self.index
        mujoco.mj_resetData(self.model, d)
        d.qpos[ix.qpos_slice] = np.concatenate([start.position_m[0], start.quaternion[0]])
        d.qvel[ix.qvel_slice] = np.concatenate([start.velocity_mps[0], start.body_rates_radps[0]])
        d.plugin_state[ix.rotor_speed_slice] = start.rotor_speeds_radps[0]
        d.plugin_state[ix.drag_coeff_slice] = start.drag_coefficients[0]
        mujoco.mj_forward(self.model, d)

    def write_dynamics(self, ids, dynamics) -> None:
        """The true dynamics (1, 7) of the episode (mjquad.task.dynamics_randomization)."""
        self.data.plugin_state[self.index.dynamics_slice] = dynamics[0]

    def step(self, commands) -> np.ndarray:
        """Run the substeps with ctrl = commands (1, 4); returns ok (1,) bool."""
        d = self.data
        before = sum(d.warning[w].number for w in _INSTABILITY_WARNINGS)
        d.ctrl[list(self.index.actuator_ids)] = commands[0]
        mujoco.mj_step(self.model, d, nstep=self.substeps)
        after = sum(d.warning[w].number for w in _INSTABILITY_WARNINGS)
        return np.array([after == before])

    def read(self) -> PhysicsState:
        d, ix = self.data, self.index
        qpos, qvel = d.qpos[ix.qpos_slice], d.qvel[ix.qvel_slice]
        return PhysicsState(qpos[None, 0:3].copy(), qpos[None, 3:7].copy(), qvel[None, 0:3].copy(),
                            qvel[None, 3:6].copy(), d.plugin_state[None, ix.rotor_speed_slice].copy())

    def cast(self, origins_m, directions_world) -> np.ndarray:
        """Ray distances (1, nray) (m, -1: nothing within range) from origins (1, 3) along unit
        directions (1, nray, 3); the drone's own geoms are excluded."""
        return self.rays.cast(origins_m, directions_world)

    def cast_body(self, origins_m, rotations, directions_body) -> np.ndarray:
        """As cast, with body-frame directions (nray, 3) and rotations (1, 3, 3) body to world."""
        return self.rays.cast_body(origins_m, rotations, directions_body)


class _BatchPhysics:
    """N simulations on a mujoco.batch.Batch thread pool: Batch.step on the drone-only
    physics_model, and the static ray caster on the full scene over as many threads."""

    def __init__(self, model: mujoco.MjModel, scene_model: mujoco.MjModel, num_envs: int,
                 substeps: int, nthread: int, max_range_m: float):
        self.model = model
        self.num_envs = num_envs
        self.batch = mujoco.batch.Batch(model, num_envs, nthread=nthread)
        self.nthread = self.batch.nthread
        self.index = quad_index(model)
        self.rays = StaticRayCaster(scene_model, quad_index(scene_model).body_id, max_range_m,
                                    nthread=self.batch.nthread)
        self._zero_clock = cpu_library().mjq_zero_clock
        self.substeps = substeps
        self._qpos = self.batch.bind("qpos")
        self._qvel = self.batch.bind("qvel")
        self._ctrl = self.batch.bind("ctrl")
        self._plugin_state = self.batch.bind("plugin_state")
        self._actuators = list(self.index.actuator_ids)

    def _instability_counts(self) -> np.ndarray:
        return self.batch.warning[:, _INSTABILITY_WARNINGS, 1].sum(axis=-1)

    def write_start(self, ids, start: EpisodeStart) -> None:
        ix = self.index
        self.batch.reset(ids, stage=int(mujoco.mjtStage.mjSTAGE_NONE))
        self._qpos[ids, ix.qpos_slice] = np.concatenate([start.position_m, start.quaternion], -1)
        self._qvel[ids, ix.qvel_slice] = np.concatenate(
            [start.velocity_mps, start.body_rates_radps], -1)
        self._plugin_state[ids, ix.rotor_speed_slice] = start.rotor_speeds_radps
        self._plugin_state[ids, ix.drag_coeff_slice] = start.drag_coefficients

    def write_dynamics(self, ids, dynamics) -> None:
        """The true dynamics (n, 7) of envs `ids` (mjquad.task.dynamics_randomization)."""
        self._plugin_state[ids, self.index.dynamics_slice] = dynamics

    def step(self, commands) -> np.ndarray:
        before = self._instability_counts()
        self._ctrl[:, self._actuators] = commands
        ok = np.ones(self.num_envs, dtype=bool)
        # MuJoCo's stage timers (clock_gettime, dozens of calls per RK4 step) cost a third of the
        # drone's physics; a zero clock turns them off while stepping (mjData.timer reads 0).
        user_clock = mujoco.get_mjcb_time()
        mujoco.set_mjcb_time(self._zero_clock)
        try:
            self.batch.step(nstep=self.substeps)
        except mujoco.batch.SimulationError as error:  # the failed ones kept their old state
            ok[error.ids] = False
        finally:
            mujoco.set_mjcb_time(user_clock)
        return ok & (self._instability_counts() == before)

    def read(self) -> PhysicsState:
        ix = self.index
        qpos, qvel = self._qpos[:, ix.qpos_slice], self._qvel[:, ix.qvel_slice]
        return PhysicsState(qpos[:, 0:3].copy(), qpos[:, 3:7].copy(), qvel[:, 0:3].copy(),
                            qvel[:, 3:6].copy(), self._plugin_state[:, ix.rotor_speed_slice].copy())

    def cast_body(self, origins_m, rotations, directions_body) -> np.ndarray:
        """Ray distances (n, nray) as _SinglePhysics.cast_body, for any n envs (origins (n, 3),
        rotations (n, 3, 3)): the scene is static, so which envs they are does not matter."""
        return self.rays.cast_body(origins_m, rotations, directions_body)


class CpuTaskRunner:
    """The task for N environments on one of the physics adapters above (NumPy task math)."""

    def __init__(self, world: TaskWorld, physics, seeds: Sequence[int | None]):
        self.world = world
        self.config: TaskConfig = world.config
        self.physics = physics
        self.num_envs = physics.num_envs
        self.nthread = physics.nthread  # for the task's compiled lookups
        self.seed(seeds)
        # A fixed store (world.fixed_checkpoints) is one row that every environment reads.
        self.checkpoints = initial_checkpoint_store(
            world.bank, 1 if world.fixed_checkpoints else self.num_envs,
            world.hover_rotor_speed_radps, keep_failures=self.config.checkpoint_failure_focus > 0)
        self.speed_limit_mps = self.config.speed_limit_mps()
        self.track_masks = None  # (N, T) bool of pin_tracks, else world.enabled_tracks for all
        self.state = None
        self.depths_m = None  # (N, 144) the rays the last observation was built from (m, -1: miss)
        # (N, B) pooled depth the sensor models last showed (held between depth updates)
        self.held_depths_m = np.zeros(
            (self.num_envs, observation_block_rays(self.config.observation).shape[0]))
        # Control latency (mjquad.task.latency): the last actions, newest first, and each
        # episode's delay in control steps.
        self.action_buffer = initial_action_buffer(
            world.platform, self.config.control_latency_max_steps, self.num_envs)
        self.latency_steps = np.zeros(self.num_envs, dtype=np.int64)
        # (N, 7) each episode's true dynamics (mjquad.task.dynamics_randomization)
        self.dynamics = nominal_dynamics(self.num_envs)
        self.from_checkpoint = np.zeros(self.num_envs, dtype=bool)
        self.physics_state = None
        # Depth against each track's own obstacles (the procedural worlds), else the scene's.
        trunks, caster = world.context.trunks, None
        if isinstance(trunks, TrunkSet):
            caster = TrunkRayCaster
        elif isinstance(trunks, ObstacleSet):
            caster = ObstacleRayCaster
        self.obstacle_rays = (None if caster is None else
                           caster(trunks, self.config.depth_max_range_m, self.nthread))

    def seed(self, seeds: Sequence[int | None]) -> None:
        self.rngs = [np.random.default_rng(seed) for seed in seeds]
        self._store_uniforms = UniformDraws(self.rngs)

    def set_training_progress(self, progress: float) -> None:
        """Speed limit of the episodes that start from now on (§4.3 schedule)."""
        self.speed_limit_mps = self.config.speed_limit_mps(float(progress))

    def pin_tracks(self, track_ids) -> None:
        """Environment i flies track track_ids[i] of the bank in every episode from now on
        (e.g. one environment per held-out forest); None: all sample the enabled tracks."""
        if track_ids is None:
            self.track_masks = None
            return
        track_ids = np.asarray(track_ids, dtype=np.int64)
        num_tracks = self.world.bank.num_tracks
        if track_ids.shape != (self.num_envs,) or np.any((track_ids < 0) | (track_ids >= num_tracks)):
            raise ValueError(f"pin_tracks needs {self.num_envs} track ids in [0, {num_tracks}), "
                             f"got {track_ids.tolist()}")
        self.track_masks = track_ids[:, None] == np.arange(num_tracks)[None, :]

    def _depths(self, physics: PhysicsState, track_id) -> np.ndarray:
        """(n, 144) distances; all misses when the observation has no depth (no rays cast).
        track_id (n,): each env's track, whose own trunks the rays see where the world has
        per-track obstacles."""
        n = physics.position_m.shape[0]
        if not self.config.uses_depth:
            return np.full((n, 144), -1.0)
        rotation = rotation_matrix_from_quaternion(physics.quaternion)  # (n, 3, 3)
        if self.obstacle_rays is not None:
            return self.obstacle_rays.cast_body(track_id, physics.position_m, rotation,
                                             self.world.context.ray_directions_body)
        # The caster turns the body-frame directions itself (per env, inside its threads).
        return self.physics.cast_body(physics.position_m, rotation,
                                      self.world.context.ray_directions_body)

    def _keep_depths(self, ids, depths) -> None:
        if self.depths_m is None:
            self.depths_m = np.full((self.num_envs, depths.shape[-1]), -1.0)
        self.depths_m[ids] = depths

    def _sense(self, ids, observation, depths, step_count) -> np.ndarray:
        """The observations of envs `ids` through the sensor models (mjquad.task.sensors),
        with each env's random numbers drawn from its own Generator."""
        draws = [draw_sensor_noise(self.rngs[i]) for i in ids]
        draws = type(draws[0])(*(np.concatenate(parts) for parts in zip(*draws)))
        observation, pooled = sense(self.config, observation, depths, self.held_depths_m[ids],
                                    step_count, draws, self.world.context.ray_directions_body)
        self.held_depths_m[ids] = pooled
        return observation

    def set_dynamics(self, ids, dynamics) -> None:
        """Fly envs `ids` with true dynamics (n, 7) until their next reset (reset draws them
        where the config randomizes dynamics; tests set MJX's draws to compare the backends)."""
        self.dynamics[ids] = dynamics
        self.physics.write_dynamics(ids, np.asarray(dynamics, dtype=np.float64))

    def reset(self, ids) -> np.ndarray:
        """Start new episodes for envs `ids` (int array); returns their observations."""
        ids = np.asarray(ids, dtype=np.int64)
        draws = [draw_reset_uniforms(self.rngs[i], 1) for i in ids]
        uniforms = ResetUniforms(*(np.concatenate(parts) for parts in zip(*draws)))
        rows = np.zeros_like(ids) if self.world.fixed_checkpoints else ids
        store = type(self.checkpoints)(*(None if field is None else field[rows]
                                         for field in self.checkpoints))
        world = self.world
        enabled = world.enabled_tracks if self.track_masks is None else self.track_masks[ids]
        start = sample_episode_starts(world.bank, store, uniforms, enabled,
                                      self.config.reset_probability, world.hover_rotor_speed_radps,
                                      world.drag_low, world.drag_high,
                                      failure_focus=self.config.checkpoint_failure_focus)
        max_latency = self.config.control_latency_max_steps
        if max_latency > 0:  # the default task draws nothing more
            self.latency_steps[ids] = [self.rngs[i].integers(0, max_latency + 1) for i in ids]
            self.action_buffer[ids] = initial_action_buffer(world.platform, max_latency, len(ids))
        self.physics.write_start(ids, start)
        if self.config.randomizes_dynamics:  # the default task draws nothing more
            uniforms = np.stack([self.rngs[i].random(NUM_UNIFORMS) for i in ids])
            self.set_dynamics(ids, draw_dynamics(self.config, uniforms))
        start_physics = PhysicsState(start.position_m, start.quaternion, start.velocity_mps,
                                     start.body_rates_radps, start.rotor_speeds_radps)
        depths = self._depths(start_physics, start.track_id)
        self._keep_depths(ids, depths)
        state, observation = begin_episodes(self.config, world.context, start, depths,
                                            self.speed_limit_mps, nthread=self.nthread)
        if self.config.has_sensor_models:
            observation = self._sense(ids, observation, depths, np.zeros(len(ids), np.int64))
        if self.state is None:
            self.state = type(state)(*(np.array(field) for field in state))  # covers every env
        else:
            for field, new in zip(self.state, state):
                field[ids] = new
        self.from_checkpoint[ids] = start.from_checkpoint
        return observation.astype(np.float32)

    def step(self, actions) -> StepResult:
        """Advance every env by one control step; returns the task's StepResult (NumPy)."""
        actions = check_actions(actions, self.num_envs)
        if self.config.control_latency_max_steps > 0:
            actions, self.action_buffer = delayed_actions(self.action_buffer, actions,
                                                          self.latency_steps)
        commands = normalized_to_ctbr(actions, self.world.platform)
        ok = self.physics.step(commands)
        physics = self.physics.read()
        depths = self._depths(physics, self.state.track_id)
        self.depths_m = np.array(depths)
        store_uniform = self._store_uniforms.draw()  # rngs[i].random() for every env i
        # The runner keeps only the returned store, so its rows are written in place.
        store = None if self.world.fixed_checkpoints else self.checkpoints
        result = task_step(self.config, self.world.context, self.state, physics, depths,
                           store, store_uniform, xp=np, physics_ok=ok,
                           nthread=self.nthread, checkpoints_in_place=True)
        if self.config.has_sensor_models:
            observation = self._sense(np.arange(self.num_envs), result.observation, depths,
                                      result.state.step_count)
            result = result._replace(observation=observation)
        self.state = result.state
        if store is not None:
            self.checkpoints = result.checkpoints
        self.physics_state = physics
        return result

    def infos(self, result: StepResult) -> dict:
        """Per-env arrays of every reward term (scaled and unscaled) and every flag."""
        info = step_metrics(result)
        info.update({f"reward_unscaled/{name}": result.terms[name] for name in REWARD_TERMS})
        info["is_success"] = result.termination.success
        info.update(result.info)
        info["track_id"] = result.state.track_id
        info["from_checkpoint"] = self.from_checkpoint.copy()
        info["speed_limit_mps"] = result.state.speed_limit_mps
        return info


def _spaces(config: TaskConfig):
    observation = spaces.Box(-np.inf, np.inf, (observation_size(config.observation),), np.float32)
    action = spaces.Box(-1.0, 1.0, (4,), np.float32)
    return observation, action


def _refuse_options(options) -> None:
    if options:
        raise ValueError(f"reset: option(s) {', '.join(map(repr, sorted(options)))} not supported; reset "
                         "takes no options (choose tracks when making the env: track=... or tracks=[...])")


class MjQuadEnv(gymnasium.Env):
    """Perception-aware quadrotor flight on one track set, one simulation (MuJoCo CPU).

    tracks: track names or paths (one scene); config: TaskConfig; render_mode: None, "human" (a
    live MuJoCo passive viewer following the drone, paced to real time; needs a display),
    "rgb_array" ((render_height, render_width, 3) uint8 of render_camera) or "depth_array" (the
    onboard depth grid the last observation was built from (true distances, before the sensor
    models of mjquad.task.sensors), (12, 12) float32 in metres within
    [0, depth_max_range_m], row 0 at the top, column 0 at the left, a miss reads the range);
    render_camera: "chase" (behind and above the drone) or "onboard" (the depth camera's view);
    render_width/height: pixels; world: a TaskWorld to fly instead of loading
    `tracks` (config and platform are then the world's), e.g. procedural forests
    (mjquad.world.forest_random).
    """

    # render_fps is 1 / control_dt_s of the config (set per instance): one frame per step.
    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 100}

    def __init__(self, tracks: Sequence[str], config: TaskConfig | None = None,
                 render_mode: str | None = None, render_camera: str = "chase",
                 render_width: int = 640, render_height: int = 480, platform=None,
                 world: TaskWorld | None = None):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, "
                             f"got {render_mode!r}")
        if render_mode == "human":
            require_display()  # before the world loads: the error is the first thing seen
        if render_camera not in RENDER_CAMERAS:
            raise ValueError(f"render_camera must be one of {RENDER_CAMERAS}, got {render_camera!r}")
        self.world = world if world is not None else load_task_world(tracks, config, platform)
        self.config = self.world.config
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.config.control_dt_s)))
        self.model = cpu_model(self.world)
        self.physics = _SinglePhysics(self.model, self.config.physics_substeps,
                                      self.config.depth_max_range_m)
        self.runner = CpuTaskRunner(self.world, self.physics, [None])
        self.observation_space, self.action_space = _spaces(self.config)
        self.render_mode = render_mode
        self.render_camera = render_camera
        self.render_size = (int(render_height), int(render_width))
        self._renderer = None
        self._episode_over = False
        self._viewer = None

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data

    @property
    def track_names(self) -> tuple:
        return self.world.track_names

    def set_training_progress(self, progress: float) -> None:
        """Fraction of training done, in [0, 1]: sets v_max of the next episodes."""
        self.runner.set_training_progress(progress)

    def reset(self, *, seed=None, options=None):
        """Gymnasium reset. No reset options are supported (the tracks are chosen when the env is
        made: gym.make(ID, track=...) or tracks=[...]); any option is refused with a ValueError
        rather than ignored."""
        _refuse_options(options)
        super().reset(seed=seed)
        if seed is not None:
            self.runner.seed([seed])
        self._episode_over = False
        observation = self.runner.reset(np.array([0]))
        info = {"track": self.world.track_names[int(self.runner.state.track_id[0])],
                "from_checkpoint": bool(self.runner.from_checkpoint[0]),
                "speed_limit_mps": float(self.runner.speed_limit_mps)}
        if self.render_mode == "human":
            self.render()
        return observation[0], info

    def step(self, action):
        if self.runner.state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._episode_over:  # the simulation past a crash or the time limit means nothing
            raise gymnasium.error.ResetNeeded("step() after the episode ended (terminated or truncated); "
                                              "call reset() first")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,):
            raise ActionError(f"action must have shape (4,), got {action.shape}")
        result = self.runner.step(action[None, :])
        info = {key: value[0].item() for key, value in self.runner.infos(result).items()}
        info["track"] = self.world.track_names[int(result.state.track_id[0])]
        terminated, truncated = bool(result.termination.terminated[0]), bool(result.termination.truncated[0])
        self._episode_over = terminated or truncated
        if self.render_mode == "human":
            self.render()
        return result.observation[0].astype(np.float32), float(result.reward[0]), terminated, truncated, info

    def render(self):
        if self.render_mode == "human":
            self._render_human()
            return None
        if self.render_mode == "depth_array":
            if self.runner.depths_m is None:
                raise gymnasium.error.ResetNeeded("call reset() before render()")
            return depth_image(self.runner.depths_m[0], self.config.depth_max_range_m)
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            height, width = self.render_size
            self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
            self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
            self._renderer = mujoco.Renderer(self.model, height=height, width=width)
        data = self.physics.data
        mujoco.mj_forward(self.model, data)
        if self.render_camera == "onboard":
            self._renderer.update_scene(data, camera=self.physics.index.camera_id)
        else:
            self._renderer.update_scene(data, camera=self._chase_camera(data))
        return self._renderer.render()

    def _render_human(self) -> None:
        data = self.physics.data
        if self._viewer is None:
            self._viewer = LiveViewer(self.model, data, self.physics.index.body_id,
                                      self.metadata["render_fps"])
        body_x = data.xmat[self.physics.index.body_id].reshape(3, 3)[:, 0]
        self._viewer.sync(heading_rad=float(np.arctan2(body_x[1], body_x[0])))

    def _chase_camera(self, data) -> mujoco.MjvCamera:
        """A camera 3 m behind and above the drone, looking along its heading."""
        camera = mujoco.MjvCamera()
        camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        camera.trackbodyid = self.physics.index.body_id
        camera.distance = 3.0
        camera.elevation = -20.0
        body_x = data.xmat[self.physics.index.body_id].reshape(3, 3)[:, 0]
        camera.azimuth = float(np.degrees(np.arctan2(body_x[1], body_x[0])))
        return camera

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


class MjQuadVectorEnv(VectorEnv):
    """N environments of the task on a mujoco.batch thread pool, autoreset in the same step.

    tracks, config, world: as MjQuadEnv; num_envs: N; nthread: worker threads (0: all CPUs).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, tracks: Sequence[str], num_envs: int, config: TaskConfig | None = None,
                 nthread: int = 0, platform=None, render_mode=None,
                 world: TaskWorld | None = None):
        if render_mode is not None:
            raise ValueError("the vector env does not render; use MjQuadEnv(render_mode='rgb_array')")
        self.world = world if world is not None else load_task_world(tracks, config, platform)
        self.config = self.world.config
        self.num_envs = int(num_envs)
        self.model = cpu_model(self.world)
        self.physics_model = physics_model(self.world)
        self.physics = _BatchPhysics(self.physics_model, self.model, self.num_envs,
                                     self.config.physics_substeps, nthread,
                                     self.config.depth_max_range_m)
        self.runner = CpuTaskRunner(self.world, self.physics, [None] * self.num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self.config.control_dt_s)))

    @property
    def track_names(self) -> tuple:
        return self.world.track_names

    @property
    def platform_params(self) -> dict:
        """The platform parameters as a plain dict (stored with trained policies)."""
        return dataclasses.asdict(self.world.platform)

    def set_training_progress(self, progress: float) -> None:
        """Fraction of training done, in [0, 1]: sets v_max of the episodes that start next."""
        self.runner.set_training_progress(progress)

    def reset(self, *, seed=None, options=None):
        """Reset every env. No reset options are supported (see MjQuadEnv.reset)."""
        _refuse_options(options)
        if seed is not None:
            seeds = list(seed) if isinstance(seed, (list, tuple)) else [
                seed + i for i in range(self.num_envs)]
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset got {len(seeds)} seeds for {self.num_envs} envs")
            self.runner.seed(seeds)
        observations = self.runner.reset(np.arange(self.num_envs))
        info = {"track_id": self.runner.state.track_id.copy(),
                "from_checkpoint": self.runner.from_checkpoint.copy()}
        return observations, info

    def step(self, actions):
        if self.runner.state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        result = self.runner.step(actions)
        observations = result.observation.astype(np.float32)
        rewards = result.reward.astype(np.float64)
        terminated = result.termination.terminated.copy()
        truncated = result.termination.truncated.copy()
        infos = self.runner.infos(result)
        done = np.flatnonzero(terminated | truncated)
        if done.size:
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in done:
                final_obs[i] = observations[i].copy()
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[done] = True
            infos["final_info"] = {key: value.copy() for key, value in infos.items()}
            infos["_final_info"] = mask
            infos["final_obs"] = final_obs
            infos["_final_obs"] = mask.copy()
            observations[done] = self.runner.reset(done)
        return observations, rewards, terminated, truncated, infos


def make_env(env, track=None, tracks=None, config: TaskConfig | None = None, platform=None,
             num_variants: int | None = None, first_seed: int = 0, processes: int | None = None,
             waypoint_margin_m: float | None = None,
             render_mode: str | None = None, render_camera: str = "chase",
             render_width: int = 640, render_height: int = 480,
             **task_overrides) -> MjQuadEnv:
    """One MuJoCo CPU environment of an env spec or its ID (mjquad.world.specs), the entry point
    Gymnasium calls for every ID. The world keywords (track .. waypoint_margin_m,
    task_overrides) are those of mjquad.backends.mjx.make_env (EnvSpec.world); the render
    keywords: see MjQuadEnv."""
    world = get_spec(env).world(track, tracks, config, platform, num_variants, first_seed,
                                processes, waypoint_margin_m, **task_overrides)
    return MjQuadEnv((), render_mode=render_mode, render_camera=render_camera,
                     render_width=render_width, render_height=render_height, world=world)


def make_vector_env(env, num_envs: int, track=None, tracks=None,
                    config: TaskConfig | None = None, platform=None,
                    num_variants: int | None = None, first_seed: int = 0,
                    processes: int | None = None, waypoint_margin_m: float | None = None,
                    nthread: int = 0, render_mode=None,
                    **task_overrides) -> MjQuadVectorEnv:
    """`num_envs` batched MuJoCo CPU environments of an env spec or its ID (Gymnasium's vector
    entry point of every ID); keywords as make_env, nthread: worker threads (0: all CPUs)."""
    world = get_spec(env).world(track, tracks, config, platform, num_variants, first_seed,
                                processes, waypoint_margin_m, **task_overrides)
    return MjQuadVectorEnv((), num_envs, nthread=nthread, render_mode=render_mode, world=world)
