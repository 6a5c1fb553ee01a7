"""The speed study (mjquad speed): reward per second, stretch returns, noise, stages, time lost."""

import math

import numpy as np
import pytest

from mjquad.evaluation import speed_study as study
from mjquad.evaluation.rollout import FlightLog
from mjquad.task.config import versioned_task_config


def test_reward_per_second_on_a_clear_stretch_matches_table_5_1_by_hand():
    v0, v1 = versioned_task_config("v0"), versioned_task_config("v1")
    rows = {row["speed_mps"]: row for row in study.reward_per_second(v0, v_max_mps=5.0)}
    # progress: c_P * |v| per second (p = |v| dt per step, 100 steps per second).
    assert rows[5.0]["progress/s"] == pytest.approx(150.0 * 5.0)
    # traveled distance: c_TD = 0.008 / l_GP per step, times d_t, 100 steps per second.
    assert rows[5.0]["traveled_distance/s"] == pytest.approx(100 * 0.008 / 50.0 * 25.0)
    # 10 m/s under a 5 m/s limit: progress x 10^-5, r_V capped at 10^1, c_V = -0.2.
    assert rows[10.0]["progress/s"] == pytest.approx(150.0 * 10.0 * 1e-5)
    assert rows[10.0]["velocity/s"] == pytest.approx(100 * -0.2 * 10.0)
    # Every ray at 10 m: r_OA = mean over the 16 pooled directions of -v.d / 101.
    assert rows[10.0]["obstacle_avoidance/s"] == pytest.approx(2 * rows[5.0]["obstacle_avoidance/s"])
    assert rows[5.0]["obstacle_avoidance/s"] < 0
    saturating = {row["speed_mps"]: row for row in study.reward_per_second(v1, v_max_mps=5.0)}
    assert saturating[10.0]["progress/s"] == pytest.approx(150.0 * 5.0)
    assert saturating[10.0]["velocity/s"] == 0.0
    total = sum(saturating[10.0][f"{name}/s"] for name in study.REWARD_TERMS)
    assert saturating[10.0]["total/s"] == pytest.approx(total)


def test_stretch_return_is_the_geometric_sum_of_the_step_reward():
    config = versioned_task_config("v0")
    per_step = sum(study.clear_stretch_terms(config, 5.0, 20.0).values())
    steps = 20.0 / (5.0 * 0.01)  # 400 steps
    expected = per_step * (1 - 0.99**steps) / (1 - 0.99)
    assert study.stretch_return(config, 5.0, 20.0, 0.99) == pytest.approx(expected)
    rows = {row["speed_mps"]: row for row in study.stretch_returns(config, 20.0, 0.99)}
    assert rows[5.0]["ratio_to_5mps"] == 1.0
    assert rows[10.0]["time_s"] == 2.0
    assert rows[20.0]["ratio_to_5mps"] > rows[10.0]["ratio_to_5mps"] > 1.5


def test_policy_noise_and_mean_step():
    class Stub:
        log_std = np.log([0.5, 0.1, 0.1, 0.01])

    noise = study.policy_noise(Stub())
    np.testing.assert_allclose(noise["std"], [0.5, 0.1, 0.1, 0.01])
    np.testing.assert_allclose(noise["mean_step_per_update"], [0.1, 0.02, 0.02, 0.002])


def test_stage_speeds_group_rows_by_schedule_stage(tmp_path):
    csv_path = tmp_path / "progress.csv"
    csv_path.write_text("env_steps,episode/mean_speed_mps\n"
                        "10,4.0\n40,5.0\n50,7.0\n90,9.0\n95,\n")
    stages = study.stage_speeds(csv_path, ((0.0, 5.0), (0.5, 10.0), (0.9, 20.0)), 100)
    assert [(s["v_max_mps"], s["rows"]) for s in stages] == [(5.0, 2), (10.0, 1), (20.0, 1)]
    assert [s["mean_speed_mps"] for s in stages] == [4.5, 7.0, 9.0]
    with pytest.raises(ValueError, match="no rows with column 'nope'"):
        study.stage_speeds(csv_path, ((0.0, 5.0),), 100, speed_column="nope")


def test_where_time_is_lost_splits_steps_by_place():
    # One run, 4 steps after the start: at the waypoint (slow), near an obstacle, twice elsewhere.
    speeds = np.array([0.0, 2.0, 5.0, 10.0, 10.0])
    positions = np.array([[0, 0, 1], [0.5, 0, 1], [5, 0, 1], [10, 0, 1], [15, 0, 1]], float)
    log = FlightLog(
        track="t", pilot="p", control_dt_s=0.1, collision_radius_m=0.25, waypoint_count=1,
        seeds=np.array([0]), time_s=np.arange(5) * 0.1, position_m=positions[None],
        velocity_mps=np.stack([speeds, 0 * speeds, 0 * speeds], -1)[None],
        quaternion=np.tile([1.0, 0, 0, 0], (1, 5, 1)), body_rates_radps=np.zeros((1, 5, 3)),
        thrust_n=np.zeros((1, 5)), sdf_m=np.array([[3.0, 3.0, 0.5, 3.0, 3.0]]),
        waypoints_passed=np.zeros((1, 5), int), actions=np.zeros((1, 4, 4)),
        reward=np.zeros((1, 4)), reward_terms={}, end_step=np.array([4]),
        outcome=np.array(["success"]))
    rows = {row["place"]: row for row in study.where_time_is_lost(log, np.array([[0.0, 0, 1]]))}
    v_ref = float(np.percentile([2.0, 5.0, 10.0, 10.0], 90))
    assert rows["at a waypoint"]["time_share"] == 0.25
    assert rows["at a waypoint"]["mean_speed_mps"] == 2.0
    assert rows["near an obstacle"]["mean_speed_mps"] == 5.0
    assert rows["elsewhere"]["mean_speed_mps"] == 10.0
    assert rows["at a waypoint"]["time_lost_s_per_run"] == pytest.approx(0.1 * (1 - 2.0 / v_ref))
    assert rows["elsewhere"]["time_lost_s_per_run"] == pytest.approx(0.0)
    assert math.isclose(rows["elsewhere"]["v_ref_mps"], v_ref)
