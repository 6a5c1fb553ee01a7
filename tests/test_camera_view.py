"""Where the depth camera looks: axis elevation of hand-made attitudes, and the speed-band split."""

import math

import numpy as np
import pytest

from mjquad.evaluation.camera_view import camera_axis_elevation_deg, camera_view_by_speed
from mjquad.evaluation.rollout import FlightLog
from mjquad.quad.model import DepthCameraConfig

LEVEL, TILTED = DepthCameraConfig(pitch_deg=0.0), DepthCameraConfig(pitch_deg=30.0)


def pitched_down(angle_deg, yaw_deg=0.0):
    """Quaternion [w, x, y, z] of a yaw about world z, then a nose-down pitch of angle_deg
    (a positive rotation about body y)."""
    half_yaw, half_pitch = math.radians(yaw_deg) / 2, math.radians(angle_deg) / 2
    yaw = np.array([math.cos(half_yaw), 0, 0, math.sin(half_yaw)])
    pitch = np.array([math.cos(half_pitch), 0, math.sin(half_pitch), 0])
    w1, x1, y1, z1 = yaw
    w2, x2, y2, z2 = pitch
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def test_axis_elevation_is_the_camera_tilt_minus_the_nose_down_pitch_at_any_yaw():
    level = np.array([1.0, 0, 0, 0])
    assert camera_axis_elevation_deg(level, LEVEL) == pytest.approx(0.0, abs=1e-9)
    assert camera_axis_elevation_deg(level, TILTED) == pytest.approx(30.0)
    assert camera_axis_elevation_deg(pitched_down(40.0), LEVEL) == pytest.approx(-40.0)
    assert camera_axis_elevation_deg(pitched_down(40.0, yaw_deg=135.0), TILTED) == pytest.approx(-10.0)
    # A roll of 90 deg about body x leaves a level body x level, whatever the camera's tilt:
    # the tilted axis then points sideways.
    rolled = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0])
    assert camera_axis_elevation_deg(rolled, TILTED) == pytest.approx(0.0, abs=1e-9)


def test_camera_view_splits_the_valid_samples_by_speed_band():
    # One run: the start sample, then 4 samples; the last is past the run's end and not counted.
    speeds = np.array([0.0, 2.0, 9.0, 9.0, 20.0])
    pitches = [0.0, 10.0, 50.0, 40.0, 60.0]
    log = FlightLog(
        track="t", pilot="p", control_dt_s=0.01, collision_radius_m=0.25, waypoint_count=1,
        seeds=np.array([0]), time_s=np.arange(5) * 0.01, position_m=np.zeros((1, 5, 3)),
        velocity_mps=np.stack([speeds, 0 * speeds, 0 * speeds], -1)[None],
        quaternion=np.stack([pitched_down(p) for p in pitches])[None],
        body_rates_radps=np.zeros((1, 5, 3)), thrust_n=np.zeros((1, 5)), sdf_m=np.ones((1, 5)),
        waypoints_passed=np.zeros((1, 5), int), actions=np.zeros((1, 4, 4)), reward=np.zeros((1, 4)),
        reward_terms={}, end_step=np.array([3]), outcome=np.array(["collision"]))
    rows = {row["speed_mps"]: row for row in camera_view_by_speed(log, LEVEL)}
    assert list(rows) == ["0-4", "8-10"]  # the 20 m/s sample is after the end
    assert rows["0-4"]["time_share"] == pytest.approx(1 / 3)
    assert rows["0-4"]["axis_elevation_deg"] == pytest.approx(-10.0)
    assert rows["0-4"]["image_below_horizon"] == 0.0
    assert rows["8-10"]["axis_elevation_deg"] == pytest.approx(-45.0)
    # The highest rays of the 90 deg grid (top row, middle columns: (+-1/12, 11/12, -1) in the
    # camera frame) are 42.4 deg above the axis: at -50 deg they point 7.6 deg below the
    # horizon, at -40 deg 2.4 deg above.
    assert rows["8-10"]["image_below_horizon"] == 0.5
    assert rows["8-10"]["p10_deg"] == pytest.approx(-49.0)
    tilted = {row["speed_mps"]: row for row in camera_view_by_speed(log, TILTED)}
    assert tilted["8-10"]["axis_elevation_deg"] == pytest.approx(-15.0)
    assert tilted["8-10"]["image_below_horizon"] == 0.0


def test_speed_command_writes_the_camera_view_of_the_policy_it_flies(tmp_path, capsys):
    import csv

    from mjquad.cli import main

    assert main(["speed", "--policy", "policies/forest_2.npz", "--track", "forest_2", "--runs", "2",
                 "--out", str(tmp_path)]) == 0
    assert "Where the depth camera of policies/forest_2.npz looks on forest_2" in capsys.readouterr().out
    with open(tmp_path / "camera_view.csv") as file:
        rows = list(csv.DictReader(file))
    assert list(rows[0]) == ["speed_mps", "time_share", "axis_elevation_deg", "p10_deg", "p90_deg",
                             "image_below_horizon"]
    assert sum(float(row["time_share"]) for row in rows) == pytest.approx(1.0)
    # The shipped policy's camera looks along body x, and its body pitches nose-down to fly.
    assert all(float(row["axis_elevation_deg"]) < 0.0 for row in rows)
