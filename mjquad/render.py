"""Offscreen videos of flights: chase camera and onboard camera side by side.

Drawn into the scene (as MuJoCo user geoms): the guiding path, the waypoints and, in the chase
view, the 144 depth rays (red up to their hit, faint grey when they hit nothing within range).
A text overlay gives the time, the speed and the waypoints passed. Rendering uses
mujoco.Renderer without shadows or reflections; on a machine without a display set
MUJOCO_GL=egl before mujoco is first imported (`MUJOCO_GL=egl mjquad render ...`).

Frames are taken every 1/fps s of simulated time starting at t = 0, so a flight of S seconds
gives floor(S * fps) + 1 frames. Video files: MP4 (or any ffmpeg format) through mediapy with the
ffmpeg of imageio-ffmpeg; a .gif path, or a machine where ffmpeg fails, gets an animated GIF
written with Pillow.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from mjquad.evaluation.pilots import evaluation_config, load_pilot, pilot_platform
from mjquad.evaluation.rollout import FlightLog, fly
from mjquad.scene.mjcf import CEILING_GROUP
from mjquad.scene.render import PATH_RGBA, add_polyline, add_waypoint
from mjquad.task.observation import rotation_matrix_from_quaternion
from mjquad.world.tracks import load_track

RAY_HIT_RGBA = np.array([1.0, 0.15, 0.1, 0.5], dtype=np.float32)
RAY_MISS_RGBA = np.array([0.7, 0.7, 0.7, 0.2], dtype=np.float32)
CHASE_DISTANCE_M = 3.0
CHASE_ELEVATION_DEG = -20.0


@dataclass
class RenderedFlight:
    frames: np.ndarray  # (F, H, 2 W, 3) uint8
    fps: float
    log: FlightLog
    video_path: Path | None


def chase_camera(model: mujoco.MjModel, data: mujoco.MjData, body_id: int) -> mujoco.MjvCamera:
    """A camera CHASE_DISTANCE_M behind and above the drone, looking along its heading."""
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    camera.trackbodyid = body_id
    camera.distance = CHASE_DISTANCE_M
    camera.elevation = CHASE_ELEVATION_DEG
    body_x = data.xmat[body_id].reshape(3, 3)[:, 0]
    camera.azimuth = float(np.degrees(np.arctan2(body_x[1], body_x[0])))
    return camera


def _add_line(scene: mujoco.MjvScene, start, end, rgba, width_px: float = 1.0) -> None:
    if scene.ngeom >= scene.maxgeom:
        return
    geom = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                        np.eye(3).ravel(), rgba)
    mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width_px,
                         np.asarray(start, dtype=np.float64), np.asarray(end, dtype=np.float64))
    scene.ngeom += 1


def draw_track(scene: mujoco.MjvScene, track) -> None:
    """Guiding path and waypoint discs."""
    add_polyline(scene, np.asarray(track.guiding_path, dtype=np.float64), 0.03, PATH_RGBA)
    for position, direction, tolerance in zip(track.waypoint_positions,
                                              track.waypoint_directions,
                                              track.waypoint_tolerances_m):
        add_waypoint(scene, position, direction, float(tolerance))


def draw_rays(scene: mujoco.MjvScene, origin_m, directions_world, distances_m,
              max_range_m: float) -> None:
    """Depth rays (R, 3) from origin (3,): up to the hit, or max range for a miss (-1)."""
    hit = distances_m >= 0
    lengths = np.where(hit, distances_m, max_range_m)
    ends = origin_m + directions_world * lengths[:, None]  # (R, 3)
    for end, is_hit in zip(ends, hit):  # one user geom per ray
        _add_line(scene, origin_m, end, RAY_HIT_RGBA if is_hit else RAY_MISS_RGBA)


def overlay_text(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """The frame (H, W, 3) with text lines in its top-left corner (Pillow, a matplotlib dependency)."""
    from PIL import Image, ImageDraw, ImageFont

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    size = max(12, frame.shape[0] // 22)
    try:
        font = ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one fixed-size default font
        font = ImageFont.load_default()
    text = "\n".join(lines)
    box = draw.multiline_textbbox((8, 6), text, font=font)
    draw.rectangle((box[0] - 4, box[1] - 3, box[2] + 4, box[3] + 3), fill=(0, 0, 0))
    draw.multiline_text((8, 6), text, fill=(255, 255, 255), font=font)
    return np.asarray(image)


class FlightCamera:
    """Renders the two views of the drone in an MjQuadEnv, with the track and rays drawn."""

    def __init__(self, env, track, width: int, height: int):
        self.env, self.track = env, track
        model = env.model
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        model.vis.quality.shadowsize = 0  # shadows cost ~10x on a CPU renderer
        try:
            self.renderer = mujoco.Renderer(model, height=height, width=width, max_geom=4000)
        except mujoco.FatalError as error:
            raise RuntimeError(f"cannot create an OpenGL context for rendering ({error}); on a "
                               "machine without a display set MUJOCO_GL=egl before mujoco is "
                               "imported") from error
        self.chase_option = mujoco.MjvOption()
        self.chase_option.geomgroup[CEILING_GROUP] = 0
        self.index = env.physics.index
        self.rays_body = env.world.context.ray_directions_body  # (144, 3)
        self.max_range_m = env.config.depth_max_range_m

    def frame(self, lines: list[str]) -> np.ndarray:
        """(H, 2 W, 3) uint8: chase view | onboard view."""
        model, data = self.env.model, self.env.data
        mujoco.mj_forward(model, data)
        state = self.env.physics.read()
        position = state.position_m[0]
        rotation = rotation_matrix_from_quaternion(state.quaternion)[0]
        directions = self.rays_body @ rotation.T  # (144, 3) world
        distances = self.env.physics.cast(position[None], directions[None])[0]

        self.renderer.update_scene(data, camera=chase_camera(model, data, self.index.body_id),
                                   scene_option=self.chase_option)
        draw_track(self.renderer.scene, self.track)
        draw_rays(self.renderer.scene, position, directions, distances, self.max_range_m)
        chase = overlay_text(self.renderer.render(), lines)
        self.renderer.update_scene(data, camera=self.index.camera_id)
        draw_track(self.renderer.scene, self.track)
        onboard = self.renderer.render().copy()
        return np.concatenate([chase, onboard], axis=1)

    def close(self):
        self.renderer.close()


def write_video(path, frames: np.ndarray, fps: float) -> Path:
    """MP4 (etc.) via mediapy + imageio-ffmpeg; GIF via Pillow for .gif or when ffmpeg fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() != ".gif":
        try:
            import imageio_ffmpeg
            import mediapy

            mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())
            mediapy.write_video(str(path), frames, fps=fps)
            return path
        except (RuntimeError, OSError) as error:
            path = path.with_suffix(".gif")
            print(f"no working ffmpeg ({error}); writing {path} instead")
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames]
    images[0].save(path, save_all=True, append_images=images[1:],
                   duration=int(round(1000 / fps)), loop=0)
    return path


def render_flight(pilot, track: str, output=None, width: int = 480, height: int = 360,
                  fps: float = 30.0, max_seconds: float | None = None, seed: int = 0,
                  plot=None) -> RenderedFlight:
    """Fly one run of `pilot` (Pilot or load_pilot spec) on `track` and film it.

    output: video path (None: frames only); width, height: pixels of each of the two views;
    max_seconds: stop the flight after this much simulated time; plot: optional PNG path for
    mjquad.evaluation.plots.flight_figure.
    """
    from mjquad.backends.mujoco_cpu import MjQuadEnv

    pilot = load_pilot(pilot) if isinstance(pilot, str) else pilot
    platform = pilot_platform(pilot)  # a policy's own drone, as trained
    parsed = load_track(track, platform)
    env = MjQuadEnv([str(track)], evaluation_config(pilot), platform=platform)
    return _film(env, parsed, pilot, output, width, height, fps, max_seconds, seed, plot)


def render_forest_variant(pilot, forest_seed: int, output=None, width: int = 480,
                          height: int = 360, fps: float = 30.0, max_seconds: float | None = None,
                          seed: int = 0, plot=None, workdir=None) -> RenderedFlight:
    """As render_flight, in the procedural forest of `forest_seed` (MjQuad-ForestRandom-v0).

    The variant's trunks are written into a scene MJCF (in `workdir`, default a temporary
    folder) so that the cameras see them; the task reads them from the world's trunk set, as
    in training. Arguments as render_flight.
    """
    import tempfile

    from mjquad.backends.mujoco_cpu import MjQuadEnv
    from mjquad.scene import load_scene
    from mjquad.scene.families import write_scene
    from mjquad.scene.random_forest import sample_forest_variant, variant_scene
    from mjquad.world.forest_random import variant_trunks
    from mjquad.world.task_world import build_task_world

    if int(forest_seed) < 0:  # numpy's seed sequences take no negative entropy
        raise ValueError(f"--forest-seed = {forest_seed}: a variant seed must be >= 0")
    pilot = load_pilot(pilot) if isinstance(pilot, str) else pilot
    platform = pilot_platform(pilot)
    variant = sample_forest_variant(int(forest_seed), collision_radius_m=platform.collision_radius_m)
    with tempfile.TemporaryDirectory() as temporary:
        xml_path = write_scene(variant_scene(variant), workdir or temporary)
        world = build_task_world(load_scene(xml_path), [variant.track], evaluation_config(pilot),
                                 platform, trunks=variant_trunks([variant]))
        env = MjQuadEnv((), world=world)
        return _film(env, variant.track, pilot, output, width, height, fps, max_seconds, seed,
                     plot)


def view_flight(pilot, track: str, seed: int = 0, max_seconds: float | None = None):
    """Fly one run of `pilot` on `track` in a live window (MuJoCo's passive viewer) at real
    speed, the guiding path and waypoints drawn. Returns the FlightLog. Closing the window lets
    the run finish without drawing. Raises mjquad.viewer.NoDisplayError on a headless machine,
    before anything is loaded."""
    from mjquad.backends.mujoco_cpu import MjQuadEnv
    from mjquad.viewer import LiveViewer, require_display

    require_display()
    pilot = load_pilot(pilot) if isinstance(pilot, str) else pilot
    platform = pilot_platform(pilot)  # a policy's own drone, as trained
    parsed = load_track(track, platform)
    env = MjQuadEnv([str(track)], evaluation_config(pilot), platform=platform)
    body_id = env.physics.index.body_id
    viewer = LiveViewer(env.model, env.data, body_id, 1.0 / env.config.control_dt_s)
    with viewer.handle.lock():
        draw_track(viewer.scene, parsed)

    def show(step: int, env_now) -> None:
        body_x = env_now.data.xmat[body_id].reshape(3, 3)[:, 0]
        viewer.sync(heading_rad=float(np.arctan2(body_x[1], body_x[0])))

    max_steps = None if max_seconds is None else int(round(max_seconds / env.config.control_dt_s))
    try:
        return fly(env, pilot, parsed, seed=seed, on_step=show, max_steps=max_steps)
    finally:
        viewer.close()
        env.close()


def _film(env, track, pilot, output, width, height, fps, max_seconds, seed,
          plot) -> RenderedFlight:
    """Fly one run in `env` (an MjQuadEnv on `track`) and film it (see render_flight)."""
    if fps <= 0:
        raise ValueError(f"fps must be > 0, got {fps}")
    camera = FlightCamera(env, track, width, height)
    dt_s = env.config.control_dt_s
    frames = []

    def capture(step: int, env_now) -> None:
        time_s = step * dt_s
        if time_s + 1e-9 < len(frames) / fps:
            return
        state = env_now.runner.state
        speed = float(np.linalg.norm(env_now.physics.read().velocity_mps[0]))
        frames.append(camera.frame([
            f"{pilot.name}  t = {time_s:5.2f} s",
            f"speed {speed:5.2f} m/s",
            f"waypoints {int(state.next_waypoint[0])}/{track.num_waypoints}"]))

    max_steps = None if max_seconds is None else int(round(max_seconds / dt_s))
    try:
        log = fly(env, pilot, track, seed=seed, on_step=capture, max_steps=max_steps)
    finally:
        camera.close()
        env.close()
    stacked = np.stack(frames)
    video_path = write_video(output, stacked, fps) if output is not None else None
    if plot is not None:
        from mjquad.evaluation.plots import flight_figure

        flight_figure(log, track, plot, sdf_grid=env.world.scene.sdf)
    return RenderedFlight(stacked, fps, log, video_path)
