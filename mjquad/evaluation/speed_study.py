"""Why learned flight does not follow the speed limit: the numbers behind the README's "Speed".

Four measurements, each a function returning rows (dicts) for a Markdown/CSV table:

- `reward_per_second`: what each reward term pays per second of flight along a straight, clear
  stretch of guiding path at a given speed (on the path, facing along it, no body rates, every
  depth ray at its maximum range), under a task config and a speed limit v_max. The terms are
  the task's own (mjquad.task.reward), evaluated on that synthetic state.
- `stretch_returns`: the discounted return (gamma per control step) of flying a stretch of given
  length at speed v, and its ratio to flying it at 5 m/s.
- `policy_noise`: a policy file's action standard deviation, and what PPO's clipped ratio lets
  one update move its mean: about clip_coef * std in normalized action units.
- `stage_speeds`: mean training speed per speed-limit stage, from a run's progress.csv.
- `where_time_is_lost`: a flown policy's time split by where it was (near an obstacle, near a
  waypoint, elsewhere), with its mean speed there and the time it lost there against flying
  that ground at its own 90th-percentile speed.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from mjquad.quad.depth import ray_directions_body
from mjquad.task.config import TaskConfig
from mjquad.task.observation import NUM_POOLED, pool_depths
from mjquad.task.reward import REWARD_TERMS, reward_terms, scale_terms

STUDY_SPEEDS_MPS = (3.0, 5.0, 10.0, 15.0, 20.0)
REFERENCE_SPEED_MPS = 5.0
STRETCH_M = 20.0
PATH_LENGTH_M = 50.0  # guiding-path length l_GP of the synthetic stretch (sets c_TD)
ARCLENGTH_M = 25.0  # where along that path the stretch is flown (d_t)
NEAR_OBSTACLE_M = 1.0  # clearance (SDF at the drone's centre) below which a step is "near an obstacle"
NEAR_WAYPOINT_M = 2.0  # distance to the next or last-passed waypoint below which a step is "at a waypoint"


def clear_stretch_terms(config: TaskConfig, speed_mps: float, v_max_mps: float) -> dict:
    """Scaled reward terms c_i r_i of one control step of straight, clear flight along +x at
    `speed_mps` under the speed limit `v_max_mps` (see the module docstring)."""
    velocity = np.array([speed_mps, 0.0, 0.0])
    rays = ray_directions_body()  # body = world here: facing +x, level
    pooled, directions = pool_depths(np.full(rays.shape[0], -1.0), rays, config.depth_max_range_m)
    step_m = speed_mps * config.control_dt_s
    terms = reward_terms(
        progress_m=np.array(step_m),
        arclength_m=np.array(ARCLENGTH_M),
        distance_to_path_m=np.array(0.0),
        d_gp_max_m=config.d_gp_max_m,
        speed_mps=np.array(speed_mps),
        v_min_mps=config.v_min_mps,
        v_max_mps=np.array(v_max_mps),
        body_x_world=np.array([1.0, 0.0, 0.0]),
        visible_point_rel_m=np.array([config.visible_point_max_ahead_m, 0.0, 0.0]),
        waypoint_passed=np.array(False),
        waypoint_distance_m=np.array(0.0),
        waypoint_tolerance_m=np.array(1.0),
        body_rates_radps=np.zeros(3),
        velocity_mps=velocity,
        pooled_depths_m=pooled.reshape(NUM_POOLED),
        pooled_directions_world=directions.reshape(NUM_POOLED, 3),
        crashed=np.array(False),
        non_finite=np.array(False),
        constrains_yaw=config.constrains_yaw,
        uses_depth=config.uses_depth,
        velocity_max_excess_mps=config.velocity_penalty_max_excess_mps,
        over_speed=config.over_speed,
    )
    _, scaled = scale_terms(terms, config.reward, np.array(PATH_LENGTH_M), np.array(10**6),
                            config.reduced_penalty_steps, config.reduced_penalty_factor)
    return {name: float(value) for name, value in scaled.items()}


def reward_per_second(config: TaskConfig, v_max_mps: float, speeds=STUDY_SPEEDS_MPS) -> list[dict]:
    """Rows {speed_mps, <term>/s ..., total/s} of clear straight flight under v_max_mps."""
    steps_per_s = 1.0 / config.control_dt_s
    rows = []
    for speed in speeds:
        scaled = clear_stretch_terms(config, speed, v_max_mps)
        row = {"speed_mps": speed, "v_max_mps": v_max_mps, "over_speed": config.over_speed}
        row.update({f"{name}/s": steps_per_s * scaled[name] for name in REWARD_TERMS})
        row["total/s"] = steps_per_s * sum(scaled.values())
        rows.append(row)
    return rows


def stretch_return(config: TaskConfig, speed_mps: float, v_max_mps: float, gamma: float,
                   stretch_m: float = STRETCH_M) -> float:
    """Discounted return sum_t gamma^t r of flying `stretch_m` at `speed_mps` (r per step of
    `clear_stretch_terms`; the last, partial step counts in proportion)."""
    per_step = sum(clear_stretch_terms(config, speed_mps, v_max_mps).values())
    steps = stretch_m / (speed_mps * config.control_dt_s)
    whole = math.floor(steps)
    discounted_steps = (1.0 - gamma**whole) / (1.0 - gamma) + (steps - whole) * gamma**whole
    return per_step * discounted_steps


def stretch_returns(config: TaskConfig, v_max_mps: float, gamma: float,
                    speeds=STUDY_SPEEDS_MPS, stretch_m: float = STRETCH_M) -> list[dict]:
    """Rows {speed_mps, time_s, return, ratio_to_5mps} for one stretch."""
    reference = stretch_return(config, REFERENCE_SPEED_MPS, v_max_mps, gamma, stretch_m)
    rows = []
    for speed in speeds:
        value = stretch_return(config, speed, v_max_mps, gamma, stretch_m)
        rows.append({"speed_mps": speed, "v_max_mps": v_max_mps, "over_speed": config.over_speed,
                     "time_s": stretch_m / speed, "return": value, "ratio_to_5mps": value / reference})
    return rows


def policy_noise(policy, clip_coef: float = 0.2) -> dict:
    """{std (4,), largest mean step per update (4,)} of a policy's state-independent Gaussian."""
    std = np.exp(np.asarray(policy.log_std, dtype=np.float64))
    return {"std": std, "mean_step_per_update": clip_coef * std}


def stage_speeds(progress_csv, schedule, final_steps: int,
                 speed_column: str = "episode/mean_speed_mps") -> list[dict]:
    """Mean of `speed_column` over the rows of each speed-limit stage of `schedule`
    ((start fraction, v_max), ...), a row's stage set by its env_steps / final_steps.

    progress_csv: a run's progress.csv (columns env_steps and the speed column; for a population
    of runs, the aggregate column or one run's `<name>/episode/...`).
    """
    with open(progress_csv, newline="") as handle:
        rows = [row for row in csv.DictReader(handle) if row.get(speed_column, "") != ""]
    if not rows:
        raise ValueError(f"{progress_csv}: no rows with column '{speed_column}'")
    starts = [start for start, _ in schedule]
    stages = []
    for index, (start, v_max) in enumerate(schedule):
        end = starts[index + 1] if index + 1 < len(starts) else math.inf
        speeds = [float(row[speed_column]) for row in rows
                  if start <= int(float(row["env_steps"])) / final_steps < end]
        stages.append({"v_max_mps": v_max, "from": start, "rows": len(speeds),
                       "mean_speed_mps": float(np.mean(speeds)) if speeds else float("nan")})
    return stages


def where_time_is_lost(log, waypoints_m: np.ndarray) -> list[dict]:
    """Time, mean speed and time lost per place of a flight log (mjquad.evaluation.rollout).

    Each valid step of each run is "at a waypoint" (within NEAR_WAYPOINT_M of the next or the
    last passed waypoint), else "near an obstacle" (clearance below NEAR_OBSTACLE_M), else
    "elsewhere". Time lost in a place: sum over its steps of dt * (1 - speed / v_ref), v_ref the
    policy's 90th-percentile speed over all its valid steps (how much faster it could have flown
    that ground at a speed it shows it can fly).
    """
    valid = log.valid()[:, 1:]  # (N, T) steps after the start sample
    speed = np.linalg.norm(log.velocity_mps[:, 1:], axis=-1)
    position = log.position_m[:, 1:]
    passed = np.clip(log.waypoints_passed[:, 1:], 0, len(waypoints_m) - 1)
    last = np.clip(log.waypoints_passed[:, 1:] - 1, 0, len(waypoints_m) - 1)
    to_next = np.linalg.norm(position - waypoints_m[passed], axis=-1)
    to_last = np.linalg.norm(position - waypoints_m[last], axis=-1)
    at_waypoint = (np.minimum(to_next, to_last) < NEAR_WAYPOINT_M) & valid
    near_obstacle = (log.sdf_m[:, 1:] < NEAR_OBSTACLE_M) & valid & ~at_waypoint
    elsewhere = valid & ~at_waypoint & ~near_obstacle
    dt = log.control_dt_s
    v_ref = float(np.percentile(speed[valid], 90)) if valid.any() else float("nan")
    total_time = dt * valid.sum()
    rows = []
    for place, mask in (("at a waypoint", at_waypoint), ("near an obstacle", near_obstacle),
                        ("elsewhere", elsewhere)):
        time_s = dt * mask.sum()
        lost_s = float(np.sum(dt * (1.0 - speed / v_ref) * mask))
        rows.append({"place": place, "time_share": time_s / total_time if total_time else 0.0,
                     "mean_speed_mps": float(speed[mask].mean()) if mask.any() else float("nan"),
                     "time_lost_s_per_run": lost_s / log.num_runs, "v_ref_mps": v_ref})
    return rows


def markdown(rows: list[dict], columns: list[str], formats: dict | None = None) -> str:
    """A Markdown table of `rows` with `columns` (formats: column -> format spec)."""
    formats = formats or {}
    lines = ["| " + " | ".join(columns) + " |", "| " + " | ".join("---" for _ in columns) + " |"]
    for row in rows:
        cells = []
        for column in columns:
            value = row[column]
            cells.append(format(value, formats.get(column, ".2f")) if isinstance(value, float)
                         else str(value))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_rows(path, rows: list[dict]) -> Path:
    """A CSV of `rows` (the columns of the first row)."""
    from mjquad.evaluation.report import write_csv

    return write_csv(Path(path), rows)
