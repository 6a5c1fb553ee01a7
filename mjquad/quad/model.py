"""Composition of a scene MJCF with the quadrotor of models/quadrotor.xml into one MjModel.

`build_model` attaches the quadrotor (names prefixed with `quad/`) to a scene and writes the
platform parameters into it:
- backend "cpu": the four actuators drive the compiled `mjquad.ctbr` plugin instance; their ctrl is
  the CTBR command [f_T N, omega_x, omega_y, omega_z rad/s] and mj_step runs controller, rotor model
  and drag in C.
- backend "mjx": no plugin (MJX cannot run one); the same actuators are plain motors whose ctrl is
  the wrench [f_T N, tau_x, tau_y, tau_z N m] set by the JAX twin (mjquad.quad.controller) before
  every physics step, and drag goes into the body's xfrc_applied.
Both use RK4 with the physics substep `timestep_s`.
"""

import dataclasses
import math
import warnings
from pathlib import Path

import mujoco
import numpy as np

from mjquad.paths import models_dir
from mjquad.quad.params import Platform, load_platform

PREFIX = "quad/"
BODY_NAME = PREFIX + "body"
JOINT_NAME = PREFIX + "root"
COM_SITE_NAME = PREFIX + "com"
CAMERA_NAME = PREFIX + "depth"
DEPTH_SENSOR_NAME = PREFIX + "depth"
PLUGIN_INSTANCE_NAME = PREFIX + "ctbr"
ACTUATOR_NAMES = tuple(PREFIX + name for name in ("thrust", "rate_x", "rate_y", "rate_z"))
ROTOR_SITE_NAMES = tuple(f"{PREFIX}rotor{i}" for i in range(1, 5))

DEFAULT_TIMESTEP_S = 0.002
# plugin_state layout of the CTBR instance: 4 rotor speeds (rad/s), 3 drag coefficients (N s/m),
# 7 numbers of the episode's true dynamics (mjquad.task.dynamics_randomization.DYNAMICS_SIZE).
PLUGIN_STATE_SIZE = 14
ROTOR_SPEED_SLICE = slice(0, 4)
DRAG_COEFF_SLICE = slice(4, 7)
DYNAMICS_SLICE = slice(7, 14)
BACKENDS = ("cpu", "mjx")

_EMPTY_SCENE_XML = """
<mujoco model="empty">
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256"
             rgb1="0.42 0.45 0.38" rgb2="0.38 0.41 0.34"/>
    <material name="ground" texture="grid" texrepeat="20 20"/>
  </asset>
  <worldbody>
    <light pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="ground" type="plane" size="50 50 0.1" material="ground"
          contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
"""


class ModelBuildError(ValueError):
    """A scene or camera setting cannot be combined with the quadrotor."""


@dataclasses.dataclass(frozen=True)
class DepthCameraConfig:
    """The 12x12 depth camera: vertical field of view (deg, square pixels so also horizontal),
    pitch of the optical axis above the body x axis (deg, positive looks up), and the range the
    task cuts distances at (m)."""

    fovy_deg: float = 90.0
    pitch_deg: float = 0.0
    max_range_m: float = 10.0
    resolution: int = 12

    def __post_init__(self):
        if not (0.0 < self.fovy_deg < 180.0):
            raise ModelBuildError(f"DepthCameraConfig: field 'fovy_deg' = {self.fovy_deg!r}: must be in (0, 180)")
        if not (-90.0 <= self.pitch_deg <= 90.0):
            raise ModelBuildError(f"DepthCameraConfig: field 'pitch_deg' = {self.pitch_deg!r}: must be in [-90, 90]")
        if not (self.max_range_m > 0.0 and math.isfinite(self.max_range_m)):
            raise ModelBuildError(f"DepthCameraConfig: field 'max_range_m' = {self.max_range_m!r}: must be > 0")
        if self.resolution != 12:
            raise ModelBuildError(f"DepthCameraConfig: field 'resolution' = {self.resolution!r}: must be 12")


def quadrotor_xml_path() -> Path:
    """The quadrotor MJCF shipped in models/."""
    return models_dir() / "quadrotor.xml"


def camera_quat(pitch_deg: float) -> np.ndarray:
    """Body-frame orientation (w, x, y, z) of the depth camera: optical axis (camera -z) along
    body +x tilted up by pitch_deg, image up (camera +y) towards body +z."""
    pitch = math.radians(pitch_deg)
    forward = np.array([math.cos(pitch), 0.0, math.sin(pitch)])  # body frame
    up = np.array([-math.sin(pitch), 0.0, math.cos(pitch)])
    right = np.cross(forward, up)
    rotation = np.column_stack([right, up, -forward])  # camera axes in body coordinates
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, rotation.flatten())
    return quat


def plugin_config(platform: Platform) -> dict:
    """The `mjquad.ctbr` config keys (strings) for a platform."""
    numbers = lambda values: " ".join(repr(float(v)) for v in values)  # noqa: E731
    return {
        "arm_length_m": repr(platform.arm_length_m),
        "inertia_kgm2": numbers(platform.inertia_kgm2),
        "thrust_min_n": repr(platform.thrust_min_n),
        "thrust_max_n": repr(platform.thrust_max_n),
        "thrust_coeff_n_s2": repr(platform.thrust_coeff_n_s2),
        "yaw_torque_coeff_m": repr(platform.yaw_torque_coeff_m),
        "motor_time_constant_s": repr(platform.motor_time_constant_s),
        "body_rate_max_rad_s": numbers(platform.body_rate_max_rad_s),
        "rate_gain_p_1_s": numbers(platform.rate_gain_p_1_s),
        "drag_coeff_n_s_per_m": numbers(platform.drag_coeff_n_s_per_m),
        "rotor_speed_init_rad_s": repr(platform.hover_rotor_speed_rad_s),
    }


def _scene_spec(scene_xml) -> mujoco.MjSpec:
    if scene_xml is None:
        return mujoco.MjSpec.from_string(_EMPTY_SCENE_XML)
    if isinstance(scene_xml, mujoco.MjSpec):
        return scene_xml
    text = str(scene_xml)
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjSpec.from_string(text)
        return mujoco.MjSpec.from_file(str(Path(text)))
    except ValueError as error:
        raise ModelBuildError(f"scene {text[:80]!r}: cannot parse MJCF: {error}") from error


def _configure_quadrotor(quad: mujoco.MjSpec, platform: Platform, camera: DepthCameraConfig) -> None:
    """Write platform and camera settings into the unprefixed quadrotor spec."""
    body = quad.body("body")
    body.mass = platform.mass_kg
    body.inertia = list(platform.inertia_kgm2)
    body.ipos = [0.0, 0.0, 0.0]
    for index, position in enumerate(platform.rotor_positions_m()):
        site = quad.site(f"rotor{index + 1}")
        site.pos = [position[0], position[1], site.pos[2]]
        site.size = [platform.propeller_radius_m, site.size[1], site.size[2]]
    cam = quad.camera("depth")
    cam.fovy = camera.fovy_deg
    cam.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT  # orientation given by quat below
    cam.quat = camera_quat(camera.pitch_deg)
    cam.resolution = [camera.resolution, camera.resolution]
    quad.plugins[0].config = plugin_config(platform)
    rate_limits = platform.body_rate_max_rad_s
    limits = [(platform.collective_thrust_min_n, platform.collective_thrust_max_n)]
    limits += [(-rate, rate) for rate in rate_limits]
    for name, limit in zip(("thrust", "rate_x", "rate_y", "rate_z"), limits):
        actuator = quad.actuator(name)
        actuator.ctrlrange = list(limit)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE


def _convert_to_motors(spec: mujoco.MjSpec) -> None:
    """MJX variant: the plugin actuators become plain motors (ctrl = wrench), no plugin."""
    for name in ACTUATOR_NAMES:
        actuator = spec.actuator(name)
        actuator.plugin.active = False
        actuator.plugin.name = ""
        actuator.set_to_motor()
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for plugin in list(spec.plugins):
        spec.delete(plugin)


def build_spec(scene_xml=None, platform: Platform | None = None, backend: str = "cpu",
               camera: DepthCameraConfig = DepthCameraConfig(),
               timestep_s: float = DEFAULT_TIMESTEP_S) -> mujoco.MjSpec:
    """The composed MjSpec (see build_model); useful to add elements before compiling."""
    if backend not in BACKENDS:
        raise ModelBuildError(f"build_model: field 'backend' = {backend!r}: expected one of {BACKENDS}")
    if not (timestep_s > 0.0 and math.isfinite(timestep_s)):
        raise ModelBuildError(f"build_model: field 'timestep_s' = {timestep_s!r}: must be > 0")
    platform = platform if platform is not None else load_platform()
    spec = _scene_spec(scene_xml)
    quad = mujoco.MjSpec.from_file(str(quadrotor_xml_path()))
    _configure_quadrotor(quad, platform, camera)
    # Both specs get the same options, so attaching raises no conflict.
    for options in (spec.option, quad.option):
        options.timestep = timestep_s
        options.integrator = mujoco.mjtIntegrator.mjINT_RK4
        options.gravity = [0.0, 0.0, -platform.gravity_m_s2]
    # The scene's options win over the quadrotor file's (which match them); silence that notice.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Attach conflict")
        spec.attach(quad, frame=spec.worldbody.add_frame(), prefix=PREFIX)
    if not spec.materials:
        spec.add_material(name=PREFIX + "default")
    if backend == "mjx":
        _convert_to_motors(spec)
    return spec


def build_model(scene_xml=None, platform: Platform | None = None, backend: str = "cpu",
                camera: DepthCameraConfig = DepthCameraConfig(),
                timestep_s: float = DEFAULT_TIMESTEP_S) -> mujoco.MjModel:
    """Compile a scene with the quadrotor.

    scene_xml: None (empty world with ground), an MJCF string, a path to an MJCF file, or an
    MjSpec holding only the world. platform: default models/platform.yaml. backend: "cpu"
    (plugin) or "mjx" (plain motors, ready for mjx.put_model). timestep_s: physics substep (s).
    """
    spec = build_spec(scene_xml, platform, backend, camera, timestep_s)
    try:
        return spec.compile()
    except ValueError as error:
        raise ModelBuildError(f"build_model: the composed model does not compile: {error}") from error


@dataclasses.dataclass(frozen=True)
class QuadIndex:
    """Addresses of the quadrotor inside a compiled model.

    qpos[qpos_slice] = position (3,) then quaternion (w, x, y, z) (4,); qvel[qvel_slice] = world
    linear velocity (3,) then body-frame angular velocity (3,). actuator_ids: thrust, rate/torque
    x, y, z. plugin_state_slice: rotor speeds (4,), drag coefficients (3,) and the true dynamics (7,)
    (CPU model only).
    """

    body_id: int
    qpos_slice: slice
    qvel_slice: slice
    actuator_ids: tuple
    camera_id: int
    depth_sensor_id: int
    depth_sensor_slice: slice
    plugin_state_slice: slice | None

    @property
    def rotor_speed_slice(self) -> slice | None:
        """plugin_state slice of the rotor speeds (rad/s), or None without plugin."""
        if self.plugin_state_slice is None:
            return None
        return slice(self.plugin_state_slice.start, self.plugin_state_slice.start + 4)

    @property
    def drag_coeff_slice(self) -> slice | None:
        """plugin_state slice of the drag coefficients (N s/m), or None without plugin."""
        if self.plugin_state_slice is None:
            return None
        return slice(self.plugin_state_slice.start + 4, self.plugin_state_slice.start + 7)

    @property
    def dynamics_slice(self) -> slice | None:
        """plugin_state slice of the true dynamics (7,) (mjquad.task.dynamics_randomization), or
        None without plugin."""
        if self.plugin_state_slice is None:
            return None
        return slice(self.plugin_state_slice.start + 7, self.plugin_state_slice.stop)


def quad_index(model: mujoco.MjModel) -> QuadIndex:
    """Look up the quadrotor's addresses in a model built by build_model."""
    joint = model.joint(JOINT_NAME)
    sensor = model.sensor(DEPTH_SENSOR_NAME)
    plugin_slice = None
    if model.nplugin:
        start = int(model.plugin_stateadr[0])
        plugin_slice = slice(start, start + int(model.plugin_statenum[0]))
    return QuadIndex(
        body_id=int(model.body(BODY_NAME).id),
        qpos_slice=slice(int(joint.qposadr[0]), int(joint.qposadr[0]) + 7),
        qvel_slice=slice(int(joint.dofadr[0]), int(joint.dofadr[0]) + 6),
        actuator_ids=tuple(int(model.actuator(name).id) for name in ACTUATOR_NAMES),
        camera_id=int(model.camera(CAMERA_NAME).id),
        depth_sensor_id=int(sensor.id),
        depth_sensor_slice=slice(int(sensor.adr[0]), int(sensor.adr[0]) + int(sensor.dim[0])),
        plugin_state_slice=plugin_slice,
    )
