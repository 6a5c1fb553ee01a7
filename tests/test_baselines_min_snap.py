"""Minimum-snap polynomials and the SE(3) controller: analytic values and properties."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjquad  # noqa: F401
from mjquad.baselines.min_snap import CONTINUOUS_DERIVATIVES, minimum_snap
from mjquad.baselines.se3_controller import Reference, ctbr_to_normalized, se3_ctbr
from mjquad.quad.controller import normalized_to_ctbr
from mjquad.quad.params import load_platform

points_3d = st.lists(st.tuples(*[st.floats(-5, 5)] * 3), min_size=2, max_size=6)


@settings(max_examples=25, deadline=None)
@given(points_3d, st.floats(0.2, 2.0), st.tuples(*[st.floats(-3, 3)] * 3))
def test_passes_the_points_with_the_start_velocity_and_is_smooth(points, duration, v0):
    points = np.asarray(points)
    durations = np.full(len(points) - 1, duration)
    poly = minimum_snap(points, durations, v0)
    knots = poly.knot_times_s
    np.testing.assert_allclose(poly.evaluate(knots), points, atol=1e-6 * (1 + np.abs(points).max()))
    np.testing.assert_allclose(poly.evaluate(0.0, 1), v0, atol=1e-6)
    np.testing.assert_allclose(poly.evaluate(0.0, 2), 0.0, atol=1e-5)
    for order in range(1, CONTINUOUS_DERIVATIVES + 1):  # C^6 at every inner knot
        before = poly.evaluate(knots[1:-1] - 1e-9, order)
        after = poly.evaluate(knots[1:-1] + 1e-9, order)
        scale = 1.0 + np.abs(before).max(initial=0.0)
        np.testing.assert_allclose(before, after, atol=1e-4 * scale)


def test_collinear_points_give_a_straight_trajectory():
    points = np.array([[0.0, 0, 1], [2.0, 0, 1], [5.0, 0, 1], [6.0, 0, 1]])
    poly = minimum_snap(points, [1.0, 1.0, 0.5])
    samples = poly.evaluate(np.linspace(0, poly.duration_s, 200))
    np.testing.assert_allclose(samples[:, 1:], [[0.0, 1.0]] * 200, atol=1e-9)


def test_time_scaling_keeps_the_path_and_divides_the_velocity():
    poly = minimum_snap(np.array([[0.0, 0, 0], [1.0, 2, 0], [3.0, 2, 1]]), [1.0, 1.5])
    slow = poly.time_scaled(2.0)
    t = np.linspace(0, poly.duration_s, 50)
    np.testing.assert_allclose(slow.evaluate(2 * t), poly.evaluate(t), atol=1e-9)
    np.testing.assert_allclose(slow.evaluate(2 * t, 1), poly.evaluate(t, 1) / 2, atol=1e-9)
    np.testing.assert_allclose(slow.evaluate(2 * t, 2), poly.evaluate(t, 2) / 4, atol=1e-8)


def hover_reference(position, yaw=0.0):
    zero = np.zeros(3)
    return Reference(np.asarray(position), zero, zero, zero, np.asarray(yaw), np.asarray(0.0))


def test_se3_at_the_reference_commands_hover_thrust_and_no_rates():
    platform = load_platform()
    command = se3_ctbr(hover_reference([1.0, 2.0, 3.0]), np.array([[1.0, 2.0, 3.0]]),
                       np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), platform)
    np.testing.assert_allclose(command, [[platform.mass_kg * platform.gravity_m_s2, 0, 0, 0]],
                               atol=1e-9)


def test_se3_corrects_position_and_yaw_errors_in_the_right_direction():
    platform = load_platform()
    # 0.1 m below the reference: more thrust, by m * K_p * 0.1.
    below = se3_ctbr(hover_reference([0, 0, 1.0]), np.array([[0, 0, 0.9]]),
                     np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), platform)
    assert below[0, 0] == pytest.approx(platform.mass_kg * (platform.gravity_m_s2 + 9.0 * 0.1))
    # Reference heading +0.2 rad: positive yaw rate K_R * sin(0.2).
    yawed = se3_ctbr(hover_reference([0, 0, 1.0], yaw=0.2), np.array([[0, 0, 1.0]]),
                     np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), platform)
    assert yawed[0, 3] == pytest.approx(9.0 * np.sin(0.2), rel=1e-6)
    # Reference ahead along +x: pitch forward (positive body y rate for a z-up, x-forward body).
    behind = se3_ctbr(hover_reference([1.0, 0, 1.0]), np.array([[0, 0, 1.0]]),
                      np.array([[1.0, 0, 0, 0]]), np.zeros((1, 3)), platform)
    assert behind[0, 2] > 0 and abs(behind[0, 1]) < 1e-9


def test_ctbr_normalization_round_trips():
    platform = load_platform()
    actions = np.random.default_rng(0).uniform(-1, 1, (20, 4))
    np.testing.assert_allclose(ctbr_to_normalized(normalized_to_ctbr(actions, platform), platform),
                               actions, atol=1e-12)
