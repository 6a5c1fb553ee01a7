"""Reward terms of eq. 4.2-4.12 on hand-made states, and their sum (eq. 4.1)."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjquad.task.config import RewardCoefficients, default_task_config
from mjquad.task.reward import (
    REWARD_TERMS,
    obstacle_avoidance,
    orientation_distance,
    reward_terms,
    scale_terms,
    speed_scale,
    velocity_penalty,
)

V_MIN, V_MAX = 0.5, 5.0


def hand_made_terms(**changes):
    """Terms for one state: 3 m/s along +x facing +x, on the path, nothing nearby."""
    inputs = dict(
        progress_m=np.array([0.03]),
        arclength_m=np.array([4.0]),
        distance_to_path_m=np.array([0.0]),
        d_gp_max_m=2.0,
        speed_mps=np.array([3.0]),
        v_min_mps=V_MIN,
        v_max_mps=V_MAX,
        body_x_world=np.array([[1.0, 0.0, 0.0]]),
        visible_point_rel_m=np.array([[5.0, 0.0, 0.0]]),
        waypoint_passed=np.array([False]),
        waypoint_distance_m=np.array([np.inf]),
        waypoint_tolerance_m=np.array([1.0]),
        body_rates_radps=np.array([[0.0, 0.0, 0.0]]),
        velocity_mps=np.array([[3.0, 0.0, 0.0]]),
        pooled_depths_m=np.full((1, 16), 10.0),
        pooled_directions_world=np.tile([0.0, 1.0, 0.0], (1, 16, 1)),
        crashed=np.array([False]),
        non_finite=np.array([False]),
        constrains_yaw=True,
        uses_depth=True,
    )
    inputs.update(changes)
    return reward_terms(**inputs)


def test_speed_scale_and_velocity_penalty_cases():
    speeds = np.array([0.0, 0.25, 0.5, 3.0, 5.0, 6.0, 7.5])
    np.testing.assert_allclose(
        speed_scale(speeds, V_MIN, V_MAX),
        [20.0**-0.5, 20.0**-0.25, 1.0, 1.0, 1.0, 10.0**-1.0, 10.0**-2.5])
    np.testing.assert_allclose(
        velocity_penalty(speeds, V_MIN, V_MAX),
        [20.0**0.5, 20.0**0.25, 0.0, 0.0, 0.0, 10.0**1.0, 10.0**2.5])


def test_too_fast_penalty_is_capped_at_the_configured_excess():
    speeds = np.array([5.5, 6.0, 7.0, 25.0])
    np.testing.assert_allclose(velocity_penalty(speeds, V_MIN, V_MAX, max_excess_mps=1.0),
                               [10.0**0.5, 10.0, 10.0, 10.0])
    assert default_task_config().velocity_penalty_max_excess_mps == 1.0


@given(st.floats(5.001, 20.0))
@settings(max_examples=30, deadline=None)
def test_speed_above_v_max_gives_ten_to_the_excess(speed):
    terms = hand_made_terms(speed_mps=np.array([speed]))
    assert terms["velocity"][0] == pytest.approx(10.0 ** (speed - V_MAX))
    # The progress is scaled by the reciprocal.
    assert terms["progress"][0] == pytest.approx(0.03 * 10.0 ** (V_MAX - speed))


def test_progress_is_scaled_by_path_distance_and_orientation():
    on_path = hand_made_terms()
    assert on_path["progress"][0] == pytest.approx(0.03)
    off_path = hand_made_terms(distance_to_path_m=np.array([0.5]))
    assert off_path["progress"][0] == pytest.approx(0.03 * (1 - 0.5 / 2.0))
    # Facing 90 degrees off the visible point: d_o = sqrt(2).
    sideways = hand_made_terms(body_x_world=np.array([[0.0, 1.0, 0.0]]))
    assert sideways["progress"][0] == pytest.approx(0.03 * math.exp(-math.sqrt(2)))
    assert sideways["orientation"][0] == pytest.approx(math.exp(math.sqrt(2)) - 1)


def test_orientation_ignores_pitch_and_height_difference():
    # Body x pitched down 60 degrees and the target 3 m higher: same horizontal direction.
    distance = orientation_distance(np.array([0.5, 0.0, -0.866]), np.array([4.0, 0.0, 3.0]))
    assert distance == pytest.approx(0.0, abs=1e-12)
    backwards = orientation_distance(np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    assert backwards == pytest.approx(2.0)


def test_privileged_variant_has_no_orientation_term():
    terms = hand_made_terms(body_x_world=np.array([[-1.0, 0.0, 0.0]]), constrains_yaw=False)
    assert terms["orientation"][0] == 0.0
    assert terms["progress"][0] == pytest.approx(0.03)


def test_obstacle_avoidance_for_known_depths_and_velocity():
    velocity = np.array([2.0, 0.0, 0.0])
    directions = np.tile([1.0, 0.0, 0.0], (16, 1))
    depths = np.full(16, 1.0)
    # Each measurement: min(0, -2 / (1 + 1)) = -1.
    assert obstacle_avoidance(velocity, depths, directions) == pytest.approx(-1.0)
    # Half of the rays look backwards (no reward for that) and the rest see 3 m.
    directions[8:] *= -1.0
    depths[:8] = 3.0
    assert obstacle_avoidance(velocity, depths, directions) == pytest.approx(0.5 * -2.0 / 10.0)
    assert hand_made_terms(uses_depth=False)["obstacle_avoidance"][0] == 0.0


def test_waypoint_traveled_distance_angular_velocity_collision():
    terms = hand_made_terms(waypoint_passed=np.array([True]),
                            waypoint_distance_m=np.array([0.25]),
                            body_rates_radps=np.array([[3.0, 0.0, 4.0]]),
                            crashed=np.array([True]))
    assert terms["waypoint"][0] == pytest.approx(0.75)
    assert terms["traveled_distance"][0] == pytest.approx(4.0)
    assert terms["angular_velocity"][0] == pytest.approx(5.0)
    assert terms["collision"][0] == 1.0
    assert hand_made_terms()["waypoint"][0] == 0.0


def test_scaled_terms_sum_to_reward_with_table_coefficients():
    terms = hand_made_terms(speed_mps=np.array([6.0]), waypoint_passed=np.array([True]),
                            waypoint_distance_m=np.array([0.5]),
                            body_x_world=np.array([[0.6, 0.8, 0.0]]),
                            body_rates_radps=np.array([[1.0, 2.0, 2.0]]),
                            pooled_depths_m=np.full((1, 16), 2.0),
                            pooled_directions_world=np.tile([1.0, 0.0, 0.0], (1, 16, 1)))
    coefficients = RewardCoefficients()
    reward, scaled = scale_terms(terms, coefficients, path_length_m=np.array([40.0]),
                                 step_count=np.array([100]), reduced_penalty_steps=30,
                                 reduced_penalty_factor=0.2)
    assert set(scaled) == set(REWARD_TERMS)
    assert reward[0] == pytest.approx(sum(scaled[name][0] for name in REWARD_TERMS))
    assert scaled["progress"][0] == pytest.approx(150.0 * terms["progress"][0])
    assert scaled["traveled_distance"][0] == pytest.approx(0.008 / 40.0 * terms["traveled_distance"][0])
    assert scaled["velocity"][0] == pytest.approx(-0.2 * 10.0)
    assert scaled["waypoint"][0] == pytest.approx(50.0)
    assert scaled["angular_velocity"][0] == pytest.approx(-0.5 * 3.0)
    assert scaled["obstacle_avoidance"][0] == pytest.approx(0.1 * -3.0 / 5.0)


def test_penalties_are_reduced_in_the_first_30_steps():
    terms = hand_made_terms(speed_mps=np.array([0.0, 0.0]),
                            body_rates_radps=np.array([[1.0, 0.0, 0.0]] * 2),
                            progress_m=np.array([0.01, 0.01]))
    _, scaled = scale_terms(terms, RewardCoefficients(), np.array([10.0, 10.0]),
                            step_count=np.array([29, 30]), reduced_penalty_steps=30,
                            reduced_penalty_factor=0.2)
    for name in ("velocity", "angular_velocity"):
        assert scaled[name][0] == pytest.approx(0.2 * scaled[name][1])
    assert scaled["progress"][0] == scaled["progress"][1]


def test_non_finite_state_keeps_only_the_crash_penalty():
    terms = hand_made_terms(speed_mps=np.array([np.nan]), velocity_mps=np.array([[np.nan] * 3]),
                            crashed=np.array([True]), non_finite=np.array([True]))
    for name in REWARD_TERMS:
        assert terms[name][0] == (1.0 if name == "collision" else 0.0)


def test_orientation_is_undefined_without_a_horizontal_direction():
    # Nothing further visible: the visible point is the drone's own closest point.
    assert orientation_distance(np.array([0.0, 1.0, 0.0]), np.array([0.0, 1e-7, 0.0])) == 0.0
    assert orientation_distance(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])) == 0.0


def test_saturating_over_speed_pays_progress_at_the_v_max_rate_and_no_velocity_penalty():
    speeds = np.array([0.25, 3.0, 5.0, 6.0, 10.0, 20.0])
    np.testing.assert_allclose(
        speed_scale(speeds, V_MIN, V_MAX, over_speed="saturating"),
        [20.0**-0.25, 1.0, 1.0, 5.0 / 6.0, 0.5, 0.25])
    np.testing.assert_allclose(
        velocity_penalty(speeds, V_MIN, V_MAX, over_speed="saturating"),
        [20.0**0.25, 0.0, 0.0, 0.0, 0.0, 0.0])
    # Progress per second p/dt * s_sp = |v| * s_sp stays v_max above the limit.
    np.testing.assert_allclose(speeds[2:] * speed_scale(speeds[2:], V_MIN, V_MAX,
                                                        over_speed="saturating"), 5.0)


def test_over_speed_shape_reaches_the_terms():
    fast = dict(speed_mps=np.array([10.0]), velocity_mps=np.array([[10.0, 0.0, 0.0]]),
                progress_m=np.array([0.1]))
    exponential = hand_made_terms(**fast, velocity_max_excess_mps=1.0)
    saturating = hand_made_terms(**fast, velocity_max_excess_mps=1.0, over_speed="saturating")
    assert exponential["progress"][0] == pytest.approx(0.1 * 10.0**-5)
    assert exponential["velocity"][0] == pytest.approx(10.0)
    assert saturating["progress"][0] == pytest.approx(0.05)
    assert saturating["velocity"][0] == 0.0
