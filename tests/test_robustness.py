"""`mjquad robustness` (mjquad.evaluation.robustness): a tiny grid of a shipped policy gives one
row per axis and value, and its zero point is exactly a plain `evaluate` of the same runs."""

import csv
import dataclasses
import math

import pytest

from mjquad.cli import main
from mjquad.evaluation import evaluate
from mjquad.evaluation.robustness import (AXES, AXIS_NAMES, axis_values, nominal_overrides,
                                          robustness_rows)
from mjquad.policy import Policy

POLICY, TRACK = "policies/forest_0.npz", "forest_0"


def test_tiny_grid_table_and_zero_point_equals_plain_evaluate(tmp_path, capsys):
    assert main(["robustness", "--policy", POLICY, "--track", TRACK, "--runs", "2",
                 "--points", "2", "--out", str(tmp_path)]) == 0
    with (tmp_path / "robustness.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [row["axis"] for row in rows] == [name for name in AXIS_NAMES for _ in range(2)]
    assert [float(row["value"]) for row in rows] == [v for axis in AXES for v in (0.0, axis.max_value)]
    assert [row["field_value"] for row in rows[2:4]] == ["0", "4"]  # latency 40 ms: 4 steps
    by_axis = {row["axis"]: row for row in rows[1::2]}  # each axis's largest value
    assert by_axis["depth_period"]["field_value"] == "25.0"  # held 40 ms: renewed at 25 Hz
    assert by_axis["attitude_noise"]["field_value"] == repr(math.radians(6.0))
    assert by_axis["inertia"]["field_value"] == "0.5"
    table = (tmp_path / "robustness.md").read_text().splitlines()
    assert len(table) == 2 + 2 * len(AXES) and table[0].startswith("| axis | value | success")
    assert (tmp_path / "robustness.png").stat().st_size > 10_000
    assert "| mass | 30 % (±) |" in capsys.readouterr().out

    plain = evaluate(POLICY, TRACK, runs=2).summary
    for row in rows[0::2]:  # every axis's zero point
        assert float(row["success_rate"]) == plain.success_rate
        assert float(row["mean_speed_mps"]) == plain.mean_speed_mps
        assert float(row["min_clearance_m"]) == plain.min_clearance_m
    perturbed = {row["axis"]: row for row in rows[1::2]}
    assert float(perturbed["wind"]["mean_speed_mps"]) != plain.mean_speed_mps


def test_bad_axis_and_points_are_one_line_errors(capsys):
    assert main(["robustness", "--policy", POLICY, "--track", TRACK, "--axes", "mass,gusts"]) == 2
    assert capsys.readouterr().err.strip() == (
        "mjquad robustness: --axes = 'mass,gusts': unknown axis gusts; known: "
        "mass, latency, depth_noise, velocity_noise, wind, inertia, thrust_coeff, motor_tau, "
        "depth_dropout, depth_period, attitude_noise")
    with pytest.raises(ValueError, match=r"^points must be >= 2 \(0 and the largest value\), got 1$"):
        axis_values(AXES[0], 1)


def test_nominal_sweeps_a_randomization_trained_policy_from_the_nominal_task(tmp_path):
    """A policy whose stored task randomizes wind and latency is flown under them at every point
    of a plain sweep; with nominal=True its zero point is the nominal task, so it equals the
    plain evaluate of the same network stored without them."""
    policy = Policy.load(POLICY)
    randomized = dataclasses.replace(
        policy, env_config={**policy.env_config, "wind_force_max_n": 1.5,
                            "control_latency_max_steps": 4})
    path = randomized.save(tmp_path / "randomized.npz")
    mass = [axis for axis in AXES if axis.name == "mass"]
    own = robustness_rows(str(path), TRACK, runs=1, points=2, axes=mass)
    nominal = robustness_rows(str(path), TRACK, runs=1, points=2, axes=mass, nominal=True)
    plain = evaluate(POLICY, TRACK, runs=1).summary
    assert nominal[0]["mean_speed_mps"] == plain.mean_speed_mps
    assert nominal[0]["min_clearance_m"] == plain.min_clearance_m
    assert own[0]["mean_speed_mps"] != plain.mean_speed_mps  # flown in 1.5 N of wind, 40 ms late
    assert nominal_overrides()["depth_rate_hz"] is None  # depth renewed every control step
    assert nominal_overrides()["control_latency_max_steps"] == 0
