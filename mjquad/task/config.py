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
    training_progress: float = 0.0  # fraction of training done, drives speed_limit_schedule
    # Cap of the excess speed |v| - v_max in the exponent of the too-fast velocity penalty
    # (eq. 4.10): r_V <= 10^cap. The thesis leaves it unbounded (see mjquad/task/reward.py).
    velocity_penalty_max_excess_mps: float = 1.0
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
    randomize_drag: bool = True  # drag coefficients drawn per episode in the platform's range
    eval_mode: bool = False  # evaluation: eval-enabled tracks, no checkpoint resets, final v_max

    def __post_init__(self):
        object.__setattr__(self, "observation", _variant(self.observation))
        _check_positive("control_dt_s", self.control_dt_s)
        _check_positive("time_limit_s", self.time_limit_s)
        _check_positive("d_gp_max_m", self.d_gp_max_m)
        _check_positive("path_search_behind_m", self.path_search_behind_m)
        _check_positive("path_search_ahead_m", self.path_search_ahead_m)
        _check_positive("velocity_penalty_max_excess_mps", self.velocity_penalty_max_excess_mps)
        _check_positive("depth_max_range_m", self.depth_max_range_m)
        _check_positive("depth_fov_deg", self.depth_fov_deg)
        _check_positive("checkpoint_spacing_m", self.checkpoint_spacing_m)
        _check_positive("visible_point_step_m", self.visible_point_step_m)
        _check_positive("visible_point_max_ahead_m", self.visible_point_max_ahead_m)
        _check_positive("visible_point_los_step_m", self.visible_point_los_step_m)
        if not (isinstance(self.physics_substeps, int) and self.physics_substeps >= 1):
            raise TaskConfigError(f"task config: physics_substeps must be an int >= 1, "
                                  f"got {self.physics_substeps!r}")
        for name in ("checkpoint_store_probability", "checkpoint_reset_probability",
                     "training_progress", "reduced_penalty_factor"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise TaskConfigError(f"task config: {name} must be in [0, 1], got {value!r}")
        if not 0.0 <= self.v_min_mps < self.speed_limit_schedule[0][1]:
            raise TaskConfigError(f"task config: v_min_mps must be in [0, first v_max), "
                                  f"got {self.v_min_mps!r}")
        _check_schedule(self.speed_limit_schedule)
        if not self.visible_line_clearance_m >= 0.5 * self.visible_point_los_step_m:
            raise TaskConfigError(
                f"task config: visible_line_clearance_m = {self.visible_line_clearance_m!r} must "
                f"be >= visible_point_los_step_m / 2 = {0.5 * self.visible_point_los_step_m!r}, "
                "or obstacles can hide between line-of-sight samples")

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
        return self.observation == ObservationVariant.DEPTH

    @property
    def constrains_yaw(self) -> bool:
        """Whether the orientation reward applies (off for the privileged baseline)."""
        return self.observation != ObservationVariant.PRIVILEGED

    @property
    def reset_probability(self) -> float:
        """Chance to reset from a checkpoint: 0 in evaluation (§4.3.1)."""
        return 0.0 if self.eval_mode else self.checkpoint_reset_probability

    def speed_limit_mps(self, training_progress: float | None = None) -> float:
        """v_max (m/s) of the schedule at `training_progress` (default: the config's; 1 in eval)."""
        if training_progress is None:
            training_progress = 1.0 if self.eval_mode else self.training_progress
        v_max = self.speed_limit_schedule[0][1]
        for start, value in self.speed_limit_schedule:
            if training_progress >= start:
                v_max = value
        return float(v_max)


def default_task_config(**overrides) -> TaskConfig:
    """A fresh TaskConfig with the thesis's settings, with `overrides` applied."""
    names = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise TaskConfigError(f"task config: unknown field(s) {unknown}; known: {sorted(names)}")
    return TaskConfig(**overrides)


def _variant(value) -> ObservationVariant:
    try:
        return ObservationVariant(value)
    except ValueError:
        known = [v.value for v in ObservationVariant]
        raise TaskConfigError(f"task config: observation must be one of {known}, "
                              f"got {value!r}") from None


def _check_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise TaskConfigError(f"task config: {name} must be a finite number > 0, got {value!r}")


def _check_schedule(schedule) -> None:
    starts = [entry[0] for entry in schedule]
    values = [entry[1] for entry in schedule]
    if not schedule or starts[0] != 0.0 or starts != sorted(starts) or min(values) <= 0:
        raise TaskConfigError(
            "task config: speed_limit_schedule must be ((0.0, v0), (p1, v1), ...) with rising "
            f"progress values and speeds > 0, got {schedule!r}"
        )
