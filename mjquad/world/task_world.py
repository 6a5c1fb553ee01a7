"""Everything fixed about a task instance, loaded once: scene, tracks, platform, sensor, config.

Both backends build their environments from a `TaskWorld`; they add only their own physics model,
`world_model(world, "cpu" | "mjx")`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np

from mjquad.quad.depth import ray_directions_body
from mjquad.quad.model import DepthCameraConfig, build_model
from mjquad.quad.params import Platform, load_platform
from mjquad.scene import Scene, load_scene
from mjquad.task.checkpoints import drag_range
from mjquad.task.config import TaskConfig, TaskConfigError, default_task_config
from mjquad.task.step import TaskContext
from mjquad.task.tracks import TrackBank, TrackBankError, build_track_bank
from mjquad.world.tracks import load_track


@dataclass(frozen=True, eq=False)
class TaskWorld:
    """A scene with its tracks stacked into a bank, and the constants the task needs (NumPy)."""

    config: TaskConfig
    platform: Platform
    scene: Scene
    track_names: tuple  # (T,) names, in bank order
    bank: TrackBank
    context: TaskContext
    enabled_tracks: np.ndarray  # (T,) bool: tracks that resets sample from
    camera: DepthCameraConfig
    hover_rotor_speed_radps: float
    drag_low: np.ndarray  # (3,) N s/m
    drag_high: np.ndarray  # (3,) N s/m
    # Checkpoint starts are the initial hovers on the guiding paths and the store records
    # nothing: set where every episode flies a new variant (the procedural forests), so a state
    # stored in one would not be flown again, and a store per environment and variant would not
    # fit in memory.
    fixed_checkpoints: bool = False


def enabled_track_mask(bank: TrackBank, eval_mode: bool) -> np.ndarray:
    """Tracks a reset may pick: the eval-enabled ones in evaluation, else the train-enabled ones.

    When no track of the bank carries the flag (e.g. a single track flagged for neither), every
    track is enabled: an environment built for one track flies that track.
    """
    flags = np.asarray(bank.eval if eval_mode else bank.train, dtype=bool)
    return flags if flags.any() else np.ones_like(flags)


def load_task_world(track_names: Sequence[str], config: TaskConfig | None = None,
                    platform: Platform | None = None) -> TaskWorld:
    """Load tracks (names or paths, one scene), their scene and SDF, and stack the tracks.

    The tracks are planned and validated for `platform` (default models/platform.yaml): its
    collision radius is the one the world's episodes end on."""
    platform = platform if platform is not None else load_platform()
    tracks = [load_track(name, platform) for name in track_names]
    scenes = sorted({str(track.scene) for track in tracks})
    if len(scenes) != 1:
        raise TrackBankError(f"tracks {list(track_names)} must share one scene, got {scenes}")
    return build_task_world(load_scene(scenes[0]), tracks, config, platform)


def depth_camera(config: TaskConfig) -> DepthCameraConfig:
    """The depth camera of a task: its field of view, tilt and range."""
    return DepthCameraConfig(fovy_deg=config.depth_fov_deg, pitch_deg=config.depth_pitch_deg,
                             max_range_m=config.depth_max_range_m)


def build_task_world(scene: Scene, tracks: Sequence, config: TaskConfig | None = None,
                     platform: Platform | None = None, trunks=None) -> TaskWorld:
    """A world from a loaded scene and parsed tracks (mjquad.track.Track) of it.

    trunks: per-track obstacles (mjquad.task.obstacles.TrunkSet, one row per track) on top of
    the scene's; with them the checkpoint store records nothing (TaskWorld.fixed_checkpoints).
    """
    config = config if config is not None else default_task_config()
    platform = platform if platform is not None else load_platform()
    if trunks is not None and config.checkpoint_failure_focus > 0:
        raise TaskConfigError(
            f"task config: checkpoint_failure_focus = {config.checkpoint_failure_focus!r} needs a "
            "checkpoint store that records states, and procedural worlds (a new variant every "
            "episode) keep a fixed one; set it to 0 for this env")
    bank = build_track_bank(tracks, config.checkpoint_spacing_m)
    camera = depth_camera(config)
    context = TaskContext(
        bank=bank,
        sdf_values=scene.sdf.values,
        sdf_origin_m=scene.sdf.origin,
        sdf_spacing_m=np.asarray(scene.sdf.spacing_m),
        ray_directions_body=ray_directions_body(camera),
        collision_radius_m=np.asarray(platform.collision_radius_m),
        bounds_lo_m=np.asarray(scene.flight_bounds_lo, dtype=np.float64),
        bounds_hi_m=np.asarray(scene.flight_bounds_hi, dtype=np.float64),
        trunks=trunks,
    )
    drag_low, drag_high = drag_range(platform, config.randomize_drag)
    return TaskWorld(
        config=config,
        platform=platform,
        scene=scene,
        track_names=tuple(track.name for track in tracks),
        bank=bank,
        context=context,
        enabled_tracks=enabled_track_mask(bank, config.eval_mode),
        camera=camera,
        hover_rotor_speed_radps=float(platform.hover_rotor_speed_rad_s),
        drag_low=drag_low,
        drag_high=drag_high,
        fixed_checkpoints=trunks is not None,
    )


def _without_static_bodies(xml_path) -> mujoco.MjSpec:
    """The scene's spec with the world's geoms and every body without a joint removed."""
    def has_joints(body: mujoco.MjsBody) -> bool:
        return bool(body.joints) or any(has_joints(child) for child in body.bodies)

    spec = mujoco.MjSpec.from_file(str(xml_path))
    for geom in list(spec.worldbody.geoms):
        spec.delete(geom)
    for body in list(spec.worldbody.bodies):
        if not has_joints(body):
            spec.delete(body)
    return spec


def world_model(world: TaskWorld, backend: str, drone_only: bool = False) -> mujoco.MjModel:
    """The world's scene with the quadrotor for backend "cpu" (plugin) or "mjx" (plain motors);
    drone_only: without the scene's static geoms and bodies (same joints and state layout).

    Sensors are off (the camera rangefinder would cast its rays at every substep; the backends
    cast the depth rays once per control step) and so are contacts (collisions come from the SDF).
    """
    scene = _without_static_bodies(world.scene.xml_path) if drone_only else world.scene.xml_path
    model = build_model(scene, world.platform, backend=backend, camera=world.camera,
                        timestep_s=world.config.physics_dt_s)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return model
