"""Settings of the perception-aware flight task (thesis §4.1.3–4.1.6, §4.3, Table 5.1).

`default_task_config()` returns a fresh `TaskConfig`; change fields with `dataclasses.replace` or
keyword arguments (`default_task_config(observation="no_depth")`). A config holds only Python
scalars and tuples, so the JAX backend can close over it as a static value.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass, field


class TaskConfigError(ValueError):
    """A task setting has an invalid value."""


class ObservationVariant(str, enum.Enum):
    """What the policy observes (see mjquad.task.observation for the layouts)."""

    DEPTH = "depth"  # thesis §4.1.5: 34 values, the perception-aware task
    # `depth` with its vectors in the yaw-aligned (heading) frame: invariant to the world's yaw
    DEPTH_HEADING = "depth_heading"
    # `depth_heading` with a finer depth image: 6 x 6 blocks of 2 x 2 rays (36 values)
    DEPTH_HEADING_FINE = "depth_heading_fine"
    NO_DEPTH = "no_depth"  # the same without the 16 depth values (18 values)
    PRIVILEGED = "privileged"  # minimum-time RL baseline: absolute position, no yaw constraint


@dataclass(frozen=True)
class RewardCoefficients:
    """Coefficients c_* of eq. 4.1 (Table 5.1). Signs are part of the coefficient."""

    progress: float = 150.0
    # c_TD = traveled_distance_per_path_length / l_GP, with l_GP the guiding-path length (m).
    traveled_distance_per_path_length: float = 0.008
    waypoint: float = 100.0
    orientation: float = -0.3
    angular_velocity: float = -0.5
    velocity: float = -0.2
    # Positive: the obstacle-avoidance term r_OA (eq. 4.11) is itself <= 0.
    obstacle_avoidance: float = 0.1
    collision: float = -150.0


# (training progress from which it applies, v_max in m/s). §4.3 fixes 5 m/s for the first half
# of training and "raised in several steps" after; the later values are ours.
DEFAULT_SPEED_LIMIT_SCHEDULE = ((0.0, 5.0), (0.5, 7.5), (0.625, 10.0), (0.75, 15.0), (0.875, 20.0))
# The -v1 task's schedule: the 5 m/s stage is kept for learning the track, but the final limit
# is reached at 60 % of training instead of 87.5 %, so most of the run is spent at speed.
FAST_SPEED_LIMIT_SCHEDULE = ((0.0, 5.0), (0.2, 10.0), (0.4, 15.0), (0.6, 20.0))


# The TaskConfig fractions of the randomized dynamics (mjquad.task.dynamics_randomization).
DYNAMICS_FRACTIONS = ("mass_randomization_fraction", "inertia_randomization_fraction",
                      "thrust_coeff_randomization_fraction",
                      "motor_time_constant_randomization_fraction")


@dataclass(frozen=True)
class TaskConfig:
    """Every setting of the task. Units are in the names (_s, _m, _mps, _deg)."""

    # --- timing (§4.1.4) ---
    control_dt_s: float = 0.01  # one policy step (100 Hz control)
    # MuJoCo steps per policy step; physics dt = control_dt_s / substeps. Two 5 ms RK4 steps keep
    # the trajectory within ~1.3 cm of a 0.5 ms reference over 2 s of saturated, aggressive flight
    # (7 m), at 2.5x the throughput of five 2 ms steps.
    physics_substeps: int = 2
    time_limit_s: float = 20.0  # episode truncation

    # --- reward (eq. 4.1–4.12, Table 5.1) ---
    reward: RewardCoefficients = field(default_factory=RewardCoefficients)
    v_min_mps: float = 0.5  # lower soft speed limit
    # Upper soft speed limit v_max by training progress in [0, 1] (set by the trainer).
    speed_limit_schedule: tuple = DEFAULT_SPEED_LIMIT_SCHEDULE
    # Fraction of the run's steps done (mjquad.task.curriculum.training_progress), which drives
    # speed_limit_schedule; a policy file's stored config holds the run's at its export.
    training_progress: float = 0.0
    # Cap of the excess speed |v| - v_max in the exponent of the too-fast velocity penalty
    # (eq. 4.10): r_V <= 10^cap. The thesis leaves it unbounded (see mjquad/task/reward.py).
    velocity_penalty_max_excess_mps: float = 1.0
    # Shape of the reward above v_max (mjquad.task.reward.OVER_SPEED_SHAPES): "exponential" is
    # eq. 4.3/4.10; "saturating" (the -v1 task) pays progress at the v_max rate and no r_V.
    over_speed: str = "exponential"
    d_gp_max_m: float = 2.0  # farther than this from the guiding path terminates (thesis: no value)
    # The closest guiding-path point (progress p, d_t and d_gp of eq. 4.2-4.6) is sought between
    # these arclengths behind and ahead of the furthest one reached in the episode. A search over
    # the whole path jumps where two distant parts of it pass close by (racing_0's last leg runs
    # 0.8 m beside its second): hovering there earned the end-of-path d_t every step, and flying
    # on lost tens of metres of progress at once. A step covers < 0.5 m; ahead, the margin is for
    # corner cutting; behind, it is short so that the way back out of a hairpin (racing_0 after
    # its fifth waypoint: legs 0.5 m apart) is not taken for the way in.
    path_search_behind_m: float = 1.0
    path_search_ahead_m: float = 5.0
    # > 0: within that range, a path point is ranked by its distance plus this weight (m) times
    # the share of the drone's velocity that runs against the path there (geometry.
    # closest_point_on_path). 0 (the thesis's plain closest point): where the path doubles back
    # on itself, a drone crossing into a doorway a few cm nearer the way out is paid the whole
    # way in and out at once, then nothing for turning back (README, "Speed", office_3).
    path_direction_weight_m: float = 0.0
    # Penalties (orientation, angular velocity, velocity, obstacle avoidance) are multiplied by
    # this factor in the first `reduced_penalty_steps` steps of an episode (§5.1: lowered, no
    # value given); a hover start is slow and unaligned, which these terms would punish.
    reduced_penalty_steps: int = 30
    reduced_penalty_factor: float = 0.2

    # --- observation (§4.1.5) ---
    observation: ObservationVariant = ObservationVariant.DEPTH
    depth_max_range_m: float = 10.0  # rays that hit nothing nearer read this
    # Field of view of the 12 x 12 depth grid (square pixels: the same across and up), centred
    # on body x tilted up by depth_pitch_deg.
    depth_fov_deg: float = 90.0
    depth_pitch_deg: float = 0.0
    # Furthest visible guiding-path point: samples every step_m up to max_ahead_m ahead of the
    # closest point; the line of sight to each is sampled every los_step_m and counts as blocked
    # where the SDF is below visible_line_clearance_m. A clearance of at least los_step_m / 2
    # means no obstacle can hide between two samples (checked below).
    visible_point_step_m: float = 0.5
    visible_point_max_ahead_m: float = 8.0
    visible_point_los_step_m: float = 0.5
    visible_line_clearance_m: float = 0.25

    # --- training instruments (§4.3) ---
    checkpoint_spacing_m: float = 1.0  # one checkpoint per metre of guiding path
    checkpoint_store_probability: float = 0.1  # chance to store the state when passing one
    checkpoint_reset_probability: float = 0.5  # chance to start from a stored checkpoint
    # Failure-focused starts (our deviation; mjquad.task.checkpoints), off at 0, the thesis's
    # uniform pick: the fraction of checkpoint starts drawn where each env's recent episodes
    # failed. A failed episode scores the checkpoint lookback_m behind the furthest point it
    # reached; every ended episode weights the earlier scores by decay.
    checkpoint_failure_focus: float = 0.0
    checkpoint_failure_lookback_m: float = 2.0
    checkpoint_failure_decay: float = 0.9
    # A curriculum on the drone's size (our deviation; off at None, the thesis's task): training
    # episodes end in a collision when the obstacles come nearer than this radius (m) instead of
    # the platform's collision_radius_m; evaluation (eval_mode) always uses the platform's. A
    # smaller sphere widens every gap by twice the difference, so a policy can first learn to pass
    # openings that leave the full-size drone a few centimetres, then be fine-tuned at full size.
    training_collision_radius_m: float | None = None
    randomize_drag: bool = True  # drag coefficients drawn per episode in the platform's range
    eval_mode: bool = False  # evaluation: eval-enabled tracks, no checkpoint resets, final v_max

    # --- sensor and dynamics randomization (toward a real drone; mjquad.task.sensors) ---
    # Defaults are none: the thesis's exact task, so the -v0 IDs are unchanged. The models act on
    # the observation only; reward and termination keep reading the true state and depth.
    # Std of Gaussian depth noise as a fraction of each ray's distance (0.05: 5 % of the range read).
    depth_noise_std_fraction: float = 0.0
    depth_dropout_probability: float = 0.0  # chance per ray and update that it reads the max range
    # Depth updated at this rate (Hz), held between updates; it must divide the control rate
    # 1 / control_dt_s. None: a new depth image every control step.
    depth_rate_hz: float | None = None
    velocity_noise_std_mps: float = 0.0  # Gaussian noise per axis on the observed velocity
    # Std (rad) per axis of a random rotation applied to the observed attitude (body frame).
    attitude_noise_std_rad: float = 0.0
    # Per episode the policy's command reaches the motors L control steps late, L drawn
    # uniformly from 0..control_latency_max_steps (an int; mjquad.task.latency). 0: no latency.
    control_latency_max_steps: int = 0
    # Per episode the drone's true dynamics differ from the platform the controller assumes
    # (mjquad.task.dynamics_randomization): each factor drawn uniformly in [1 - f, 1 + f] of the
    # fraction f (< 1), the wind's magnitude uniformly in [0, wind_force_max_n] with a uniform
    # heading. The wind is a constant horizontal force on the drone (N), not an air velocity.
    mass_randomization_fraction: float = 0.0  # mass m (1 +- f)
    inertia_randomization_fraction: float = 0.0  # inertia J (1 +- f), one factor for all axes
    thrust_coeff_randomization_fraction: float = 0.0  # rotor thrust coefficient c_f (1 +- f)
    motor_time_constant_randomization_fraction: float = 0.0  # motor time constant (1 +- f)
    wind_force_max_n: float = 0.0  # largest constant horizontal wind force (N)

    def __post_init__(self):
        object.__setattr__(self, "observation", _variant(self.observation))
        _check_positive("control_dt_s", self.control_dt_s)
        _check_positive("time_limit_s", self.time_limit_s)
        _check_positive("d_gp_max_m", self.d_gp_max_m)
        _check_positive("path_search_behind_m", self.path_search_behind_m)
        _check_positive("path_search_ahead_m", self.path_search_ahead_m)
        _check_non_negative("path_direction_weight_m", self.path_direction_weight_m, " (m)")
        _check_positive("velocity_penalty_max_excess_mps", self.velocity_penalty_max_excess_mps)
        _check_positive("depth_max_range_m", self.depth_max_range_m)
        _check_positive("depth_fov_deg", self.depth_fov_deg)
        _check_positive("checkpoint_spacing_m", self.checkpoint_spacing_m)
        if self.training_collision_radius_m is not None:
            _check_positive("training_collision_radius_m", self.training_collision_radius_m)
        _check_non_negative("checkpoint_failure_lookback_m", self.checkpoint_failure_lookback_m,
                            " (m)")
        _check_positive("visible_point_step_m", self.visible_point_step_m)
        _check_positive("visible_point_max_ahead_m", self.visible_point_max_ahead_m)
        _check_positive("visible_point_los_step_m", self.visible_point_los_step_m)
        if not (isinstance(self.physics_substeps, int) and self.physics_substeps >= 1):
            raise TaskConfigError(f"task config: physics_substeps must be an int >= 1, "
                                  f"got {self.physics_substeps!r}")
        for name in ("checkpoint_store_probability", "checkpoint_reset_probability",
                     "checkpoint_failure_focus", "checkpoint_failure_decay",
                     "training_progress", "reduced_penalty_factor"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise TaskConfigError(f"task config: {name} must be in [0, 1], got {value!r}")
        if not 0.0 <= self.v_min_mps < self.speed_limit_schedule[0][1]:
            raise TaskConfigError(f"task config: v_min_mps must be in [0, first v_max), "
                                  f"got {self.v_min_mps!r}")
        _check_schedule(self.speed_limit_schedule)
        if self.over_speed not in ("exponential", "saturating"):
            raise TaskConfigError(f"task config: over_speed must be 'exponential' or "
                                  f"'saturating', got {self.over_speed!r}")
        self._check_sensor_models()
        if not self.visible_line_clearance_m >= 0.5 * self.visible_point_los_step_m:
            raise TaskConfigError(
                f"task config: visible_line_clearance_m = {self.visible_line_clearance_m!r} must "
                f"be >= visible_point_los_step_m / 2 = {0.5 * self.visible_point_los_step_m!r}, "
                "or obstacles can hide between line-of-sight samples")

    def _check_sensor_models(self) -> None:
        for name in ("depth_noise_std_fraction", "velocity_noise_std_mps",
                     "attitude_noise_std_rad"):
            _check_non_negative(name, getattr(self, name))
        if not (isinstance(self.depth_dropout_probability, (int, float))
                and 0.0 <= self.depth_dropout_probability <= 1.0):
            raise TaskConfigError(f"task config: depth_dropout_probability must be in [0, 1], "
                                  f"got {self.depth_dropout_probability!r}")
        latency = self.control_latency_max_steps
        if isinstance(latency, bool) or not isinstance(latency, int) or latency < 0:
            raise TaskConfigError(f"task config: control_latency_max_steps must be an int >= 0 "
                                  f"(control steps of {self.control_dt_s} s), got {latency!r}")
        for name in DYNAMICS_FRACTIONS:
            value = getattr(self, name)
            if not (_is_number(value) and 0.0 <= value < 1.0):
                raise TaskConfigError(f"task config: {name} must be a number in [0, 1), "
                                      f"got {value!r}")
        if not (_is_number(self.wind_force_max_n) and self.wind_force_max_n >= 0):
            raise TaskConfigError(f"task config: wind_force_max_n must be a finite number >= 0, "
                                  f"got {self.wind_force_max_n!r}")
        if self.depth_rate_hz is not None:
            _check_positive("depth_rate_hz", self.depth_rate_hz)
            ratio = 1.0 / (self.control_dt_s * self.depth_rate_hz)
            if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
                raise TaskConfigError(
                    f"task config: depth_rate_hz = {self.depth_rate_hz!r} must divide the control "
                    f"rate 1 / control_dt_s = {1.0 / self.control_dt_s:g} Hz a whole number of "
                    f"times (it is {ratio:g} times)")

    @property
    def depth_update_every_steps(self) -> int:
        """Control steps between two depth images (1: every step; see depth_rate_hz)."""
        if self.depth_rate_hz is None:
            return 1
        return int(round(1.0 / (self.control_dt_s * self.depth_rate_hz)))

    @property
    def has_sensor_models(self) -> bool:
        """Whether any sensor model changes the observation (none in the -v0 task)."""
        return (self.depth_noise_std_fraction > 0 or self.depth_dropout_probability > 0
                or self.depth_update_every_steps > 1 or self.velocity_noise_std_mps > 0
                or self.attitude_noise_std_rad > 0)

    @property
    def randomizes_dynamics(self) -> bool:
        """Whether episodes draw their true dynamics (none in the -v0 task)."""
        return (any(getattr(self, name) > 0 for name in DYNAMICS_FRACTIONS)
                or self.wind_force_max_n > 0)

    @property
    def physics_dt_s(self) -> float:
        """MuJoCo timestep (s) that makes `physics_substeps` steps last one control step."""
        return self.control_dt_s / self.physics_substeps

    @property
    def max_episode_steps(self) -> int:
        """Policy steps after which an episode is truncated."""
        return int(round(self.time_limit_s / self.control_dt_s))

    @property
    def uses_depth(self) -> bool:
        """Whether the observation (and the obstacle-avoidance reward) uses the depth rays."""
        return self.observation in (ObservationVariant.DEPTH, ObservationVariant.DEPTH_HEADING,
                                    ObservationVariant.DEPTH_HEADING_FINE)

    @property
    def constrains_yaw(self) -> bool:
        """Whether the orientation reward applies (off for the privileged baseline)."""
        return self.observation != ObservationVariant.PRIVILEGED

    @property
    def reset_probability(self) -> float:
        """Chance to reset from a checkpoint: 0 in evaluation (§4.3.1)."""
        return 0.0 if self.eval_mode else self.checkpoint_reset_probability

    @property
    def start_training_progress(self) -> float:
        """The training progress an env starts from: the config's, or 1 in evaluation (which
        flies at the final v_max)."""
        return 1.0 if self.eval_mode else float(self.training_progress)

    def speed_limit_mps(self, training_progress: float | None = None) -> float:
        """v_max (m/s) of the schedule at `training_progress` (default: start_training_progress)."""
        from mjquad.task.curriculum import speed_limit_mps

        if training_progress is None:
            training_progress = self.start_training_progress
        return float(speed_limit_mps(self.speed_limit_schedule, training_progress))


# Task versions of the env IDs (MjQuad-<Family>-<version>): the fields each changes from the
# defaults. v0 is the thesis's task; v1 is the high-speed task (README, "Speed").
TASK_VERSIONS = {
    "v0": {},
    "v1": {"over_speed": "saturating", "speed_limit_schedule": FAST_SPEED_LIMIT_SCHEDULE},
}


def versioned_task_config(version: str, **overrides) -> TaskConfig:
    """A fresh TaskConfig of task version `version` (TASK_VERSIONS), with `overrides` applied."""
    if version not in TASK_VERSIONS:
        raise TaskConfigError(f"task config: unknown task version {version!r}; known: "
                              f"{sorted(TASK_VERSIONS)}")
    return default_task_config(**{**TASK_VERSIONS[version], **overrides})


def default_task_config(**overrides) -> TaskConfig:
    """A fresh TaskConfig with the thesis's settings, with `overrides` applied."""
    names = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise TaskConfigError(f"task config: unknown field(s) {unknown}; known: {sorted(names)}")
    return TaskConfig(**overrides)


def task_config_dict(config: TaskConfig) -> dict:
    """Every field of `config` as JSON values (what policy files store): tuples as lists, the
    observation variant by its value, the reward coefficients as a dict of their fields."""
    def plain(value):
        if isinstance(value, enum.Enum):
            return value.value
        if isinstance(value, (list, tuple)):
            return [plain(item) for item in value]
        if isinstance(value, dict):
            return {key: plain(item) for key, item in value.items()}
        return value

    return plain(dataclasses.asdict(config))


def task_config_from_dict(raw: dict, defaults: TaskConfig, source: str = "<dict>") -> TaskConfig:
    """The TaskConfig that task_config_dict wrote (lists back to tuples, the reward to its
    dataclass). A field `raw` lacks keeps its value in `defaults`, so a file written before a
    field was added reads as the task it flew (new fields default to the old behaviour, see
    TASK_VERSIONS); a field TaskConfig does not have is a TaskConfigError naming `source`."""
    if not isinstance(raw, dict):
        raise TaskConfigError(f"{source}: expected a mapping of TaskConfig fields, got {raw!r}")
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(raw) - fields)
    if unknown:
        raise TaskConfigError(f"{source}: unknown task config field(s) {unknown}; known: "
                              f"{sorted(fields)}")
    values = {}
    for name, value in raw.items():
        if name == "reward":
            reward_fields = {f.name for f in dataclasses.fields(RewardCoefficients)}
            if not isinstance(value, dict) or not set(value) <= reward_fields:
                raise TaskConfigError(f"{source}: field 'reward': expected a mapping of "
                                      f"{sorted(reward_fields)}, got {value!r}")
            value = dataclasses.replace(defaults.reward, **value)
        elif isinstance(getattr(defaults, name), tuple):
            value = _as_tuples(value)
        values[name] = value
    try:
        return dataclasses.replace(defaults, **values)
    except (TypeError, ValueError) as error:
        raise TaskConfigError(f"{source}: {error}") from None


def _as_tuples(value):
    if isinstance(value, (list, tuple)):
        return tuple(_as_tuples(item) for item in value)
    return value


def _variant(value) -> ObservationVariant:
    try:
        return ObservationVariant(value)
    except ValueError:
        known = [v.value for v in ObservationVariant]
        raise TaskConfigError(f"task config: observation must be one of {known}, "
                              f"got {value!r}") from None


def _is_number(value) -> bool:
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value))


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise TaskConfigError(f"task config: {name} must be a finite number > 0, got {value!r}")


def _check_non_negative(name: str, value: float, unit: str = "") -> None:
    """unit: shown after the bound, e.g. " (m)"."""
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise TaskConfigError(f"task config: {name} must be a finite number >= 0{unit}, "
                              f"got {value!r}")


def _check_schedule(schedule) -> None:
    starts = [entry[0] for entry in schedule]
    values = [entry[1] for entry in schedule]
    if not schedule or starts[0] != 0.0 or starts != sorted(starts) or min(values) <= 0:
        raise TaskConfigError(
            "task config: speed_limit_schedule must be ((0.0, v0), (p1, v1), ...) with rising "
            f"progress values and speeds > 0, got {schedule!r}"
        )
