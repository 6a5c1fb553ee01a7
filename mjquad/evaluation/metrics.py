"""Per-run results and their summary, from a FlightLog.

Definitions (all per run, up to and including its last sample):
  flight_time_s        time from the start to the step that passed the last waypoint (successful
                       runs only; resolution one control step, 10 ms by default)
  mean_speed_mps       mean of |v| over the run's samples; max_speed_mps their maximum
  min_clearance_m      min over the samples of SDF(centre) - collision radius: the gap between
                       the drone's collision sphere and the nearest obstacle (< 0 means a collision)
  waypoints_passed     waypoints passed in order
  end_position_m       where the run ended: the crash location for a crash
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from mjquad.evaluation.rollout import FlightLog


@dataclass(frozen=True)
class RunResult:
    run: int
    seed: int
    outcome: str  # mjquad.evaluation.rollout.OUTCOMES
    success: bool
    flight_time_s: float | None
    end_time_s: float
    mean_speed_mps: float
    max_speed_mps: float
    min_clearance_m: float
    waypoints_passed: int
    waypoint_count: int
    end_position_m: tuple

    def as_row(self) -> dict:
        row = asdict(self)
        row["end_x_m"], row["end_y_m"], row["end_z_m"] = row.pop("end_position_m")
        return row


@dataclass(frozen=True)
class EvaluationSummary:
    track: str
    method: str
    runs: int
    seed: int
    success_rate: float
    best_time_s: float | None
    mean_time_s: float | None
    mean_speed_mps: float
    max_speed_mps: float
    min_clearance_m: float
    mean_waypoints_passed: float
    waypoint_count: int
    crashes: tuple  # ((outcome, (x, y, z) m, time s), ...) of every run that did not succeed


def run_results(log: FlightLog) -> list[RunResult]:
    """One RunResult per run of the log."""
    valid = log.valid()  # (N, T + 1)
    speed = np.linalg.norm(log.velocity_mps, axis=-1)  # (N, T + 1)
    count = valid.sum(axis=1)
    mean_speed = np.where(valid, speed, 0.0).sum(axis=1) / count
    max_speed = np.where(valid, speed, -np.inf).max(axis=1)
    clearance = np.where(valid, log.sdf_m, np.inf).min(axis=1) - log.collision_radius_m
    runs = np.arange(log.num_runs)
    end_position = log.position_m[runs, log.end_step]  # (N, 3)
    passed = log.waypoints_passed[runs, log.end_step]
    results = []
    for run in runs:  # assembling records, not array math
        success = log.outcome[run] == "success"
        end_time = float(log.time_s[log.end_step[run]])
        results.append(RunResult(
            run=int(run), seed=int(log.seeds[run]), outcome=str(log.outcome[run]),
            success=bool(success), flight_time_s=end_time if success else None,
            end_time_s=end_time, mean_speed_mps=float(mean_speed[run]),
            max_speed_mps=float(max_speed[run]), min_clearance_m=float(clearance[run]),
            waypoints_passed=int(passed[run]), waypoint_count=log.waypoint_count,
            end_position_m=tuple(float(v) for v in end_position[run])))
    return results


def summarize(results: list[RunResult], track: str, method: str, seed: int) -> EvaluationSummary:
    """Success rate, best and mean flight time over successful runs, speeds, clearance, crashes."""
    times = [r.flight_time_s for r in results if r.success]
    crashes = tuple((r.outcome, r.end_position_m, r.end_time_s) for r in results if not r.success)
    return EvaluationSummary(
        track=track, method=method, runs=len(results), seed=int(seed),
        success_rate=float(np.mean([r.success for r in results])),
        best_time_s=float(min(times)) if times else None,
        mean_time_s=float(np.mean(times)) if times else None,
        mean_speed_mps=float(np.mean([r.mean_speed_mps for r in results])),
        max_speed_mps=float(max(r.max_speed_mps for r in results)),
        min_clearance_m=float(min(r.min_clearance_m for r in results)),
        mean_waypoints_passed=float(np.mean([r.waypoints_passed for r in results])),
        waypoint_count=results[0].waypoint_count,
        crashes=crashes,
    )
