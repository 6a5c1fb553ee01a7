"""Physics of thesis section 3.1 through the compiled plugin (mj_step), checked against analytic values."""

import math

import mujoco
import numpy as np
import pytest

import mjquad  # noqa: F401  (loads the plugin)
from mjquad.quad import controller
from mjquad.quad.model import build_model, quad_index
from mjquad.quad.params import load_platform

PLATFORM = load_platform()
TIMESTEP_S = 0.002


@pytest.fixture(scope="module")
def model():
    model = build_model(platform=PLATFORM, timestep_s=TIMESTEP_S)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR  # depth is not needed here
    return model


def _rollout(model, data, command, seconds):
    """Step with a constant CTBR command; return body rates (steps, 3) after every step."""
    index = quad_index(model)
    data.ctrl[list(index.actuator_ids)] = command
    rates = []
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
        rates.append(data.qvel[index.qvel_slice][3:6].copy())
    return np.array(rates)


def test_hover_at_analytic_thrust_holds_position(model):
    data = mujoco.MjData(model)
    index = quad_index(model)
    start = data.qpos[index.qpos_slice][:3].copy()
    _rollout(model, data, [PLATFORM.mass_kg * PLATFORM.gravity_m_s2, 0, 0, 0], seconds=2.0)
    drift_m = np.linalg.norm(data.qpos[index.qpos_slice][:3] - start)
    assert drift_m < 0.01
    rotor_thrust = PLATFORM.thrust_coeff_n_s2 * data.plugin_state[index.rotor_speed_slice] ** 2
    assert rotor_thrust == pytest.approx(np.full(4, PLATFORM.hover_thrust_n / 4), rel=1e-9)


def _second_order_rise_time_90(gain_1_s, motor_tau_s):
    """0-90% rise time of Kp / (k s^2 + s + Kp): the rate loop linearized about hover, where each
    rotor's thrust follows its command with the motor time constant k (f = c_f Omega^2)."""
    zeta = 1.0 / (2.0 * math.sqrt(gain_1_s * motor_tau_s))
    natural = math.sqrt(gain_1_s / motor_tau_s)
    damped = natural * math.sqrt(1.0 - zeta**2)
    t = np.linspace(0.0, 1.0, 200001)
    response = 1.0 - np.exp(-zeta * natural * t) * (
        np.cos(damped * t) + zeta / math.sqrt(1.0 - zeta**2) * np.sin(damped * t))
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    return t[np.argmax(response >= 0.9)], overshoot


def test_roll_rate_step_rise_time_and_steady_state(model):
    step_rad_s = 5.0
    data = mujoco.MjData(model)
    rates = _rollout(model, data, [PLATFORM.hover_thrust_n, step_rad_s, 0, 0], seconds=1.0)
    roll = rates[:, 0]
    t = (np.arange(len(roll)) + 1) * TIMESTEP_S
    rise_90_s = t[np.argmax(roll >= 0.9 * step_rad_s)]
    bound_s, overshoot = _second_order_rise_time_90(PLATFORM.rate_gain_p_1_s[0],
                                                    PLATFORM.motor_time_constant_s)
    # the discrete loop may lag the continuous one by up to two substeps
    assert rise_90_s <= bound_s + 2 * TIMESTEP_S
    assert rise_90_s >= bound_s - 2 * TIMESTEP_S
    assert roll.max() <= step_rad_s * (1 + overshoot + 0.01)
    steady = roll[t > 0.8].mean()
    assert abs(steady - step_rad_s) <= 0.02 * step_rad_s
    assert np.abs(rates[t > 0.8, 1:]).max() < 1e-6  # no cross-coupling into pitch and yaw


def test_terminal_velocity_under_constant_tilt_matches_linear_drag(model):
    data = mujoco.MjData(model)
    index = quad_index(model)
    tilt = np.zeros(4)
    mujoco.mju_euler2Quat(tilt, np.array([0.5, -0.3, 0.8]), "xyz")
    data.qpos[index.qpos_slice][3:7] = tilt
    thrust_n = 0.9 * PLATFORM.hover_thrust_n
    rates = _rollout(model, data, [thrust_n, 0, 0, 0], seconds=30.0)
    assert np.abs(rates).max() < 1e-9  # zero rate command keeps the tilt
    rotation = controller.quat_to_rotation(tilt, np)
    gravity = np.array([0.0, 0.0, -PLATFORM.gravity_m_s2])
    drag = np.asarray(PLATFORM.drag_coeff_n_s_per_m)
    # 0 = R (f_T e_z - C R^T v) + m g  =>  v = R C^-1 (f_T e_z + m R^T g)
    expected = rotation @ ((np.array([0, 0, thrust_n]) + PLATFORM.mass_kg * rotation.T @ gravity) / drag)
    velocity = data.qvel[index.qvel_slice][:3]
    assert np.linalg.norm(velocity - expected) <= 0.02 * np.linalg.norm(expected)


def test_over_limit_commands_keep_rotors_in_range(model):
    data = mujoco.MjData(model)
    index = quad_index(model)
    c_f = PLATFORM.thrust_coeff_n_s2
    commands = [[100.0, 40.0, -40.0, 10.0], [-5.0, -40.0, 40.0, -10.0], [28.0, 15.0, 15.0, 3.0]]
    for command in commands:
        data.ctrl[list(index.actuator_ids)] = command
        for _ in range(100):
            mujoco.mj_step(model, data)
            thrust = c_f * data.plugin_state[index.rotor_speed_slice] ** 2
            assert thrust.min() >= PLATFORM.thrust_min_n - 1e-9
            assert thrust.max() <= PLATFORM.thrust_max_n + 1e-9
            assert 0.0 <= data.actuator_force[index.actuator_ids[0]] <= 4 * PLATFORM.thrust_max_n + 1e-9


def test_allocation_prioritizes_roll_pitch_then_collective_then_yaw():
    lever, kappa = PLATFORM.rotor_lever_m, PLATFORM.yaw_torque_coeff_m
    f_min, f_max = PLATFORM.thrust_min_n, PLATFORM.thrust_max_n

    def allocated_wrench(thrust_n, torque):
        thrust = controller.allocate(np.array(thrust_n), np.array(torque), PLATFORM, np)
        assert thrust.min() >= f_min and thrust.max() <= f_max
        return controller.mix_wrench(thrust, PLATFORM, np)

    # unsaturated: exact
    assert allocated_wrench(8.0, [0.1, -0.05, 0.02]) == pytest.approx([8.0, 0.1, -0.05, 0.02])
    # full collective + roll + yaw: roll kept exactly, yaw dropped first, collective shifted down
    wrench = allocated_wrench(28.0, [0.2, 0.0, 0.05])
    roll_share = 0.2 / (4 * lever)
    assert wrench == pytest.approx([4 * (f_max - roll_share), 0.2, 0.0, 0.0])
    # a yaw request that fits beside roll/pitch is kept, collective unchanged
    assert allocated_wrench(14.0, [0.2, 0.0, 0.1]) == pytest.approx([14.0, 0.2, 0.0, 0.1])
    # yaw beyond the room: reduced until a rotor reaches a limit, roll/pitch and collective kept
    wrench = allocated_wrench(14.0, [0.0, 0.0, 1.0])
    assert wrench[:3] == pytest.approx([14.0, 0.0, 0.0])
    assert wrench[3] == pytest.approx(kappa * 4 * (14.0 / 4 - f_min))
    # zero collective: thrust raised so that the roll torque is still produced
    assert allocated_wrench(0.0, [0.1, 0.0, 0.0]) == pytest.approx([4 * 0.1 / (4 * lever), 0.1, 0, 0])
    # roll/pitch alone beyond the range: scaled with their ratio kept, rotors at both limits
    wrench = allocated_wrench(14.0, [2.0, 1.0, 0.5])
    assert wrench[1] / wrench[2] == pytest.approx(2.0)
    assert wrench[3] == pytest.approx(0.0)
    thrust = controller.allocate(np.array(14.0), np.array([2.0, 1.0, 0.5]), PLATFORM, np)
    assert thrust.max() == pytest.approx(f_max) and thrust.min() == pytest.approx(f_min)


@pytest.mark.parametrize("rotor", range(4))
def test_per_rotor_torque_signs_follow_eq_3_9(rotor):
    thrust = np.zeros(4)
    thrust[rotor] = 1.0
    wrench = controller.mix_wrench(thrust, PLATFORM, np)
    # r x f with f along body +z, at the rotor position
    moment = np.cross(PLATFORM.rotor_positions_m()[rotor], [0.0, 0.0, 1.0])
    assert wrench[:3] == pytest.approx([1.0, moment[0], moment[1]])
    expected_signs = {0: (1, -1, 1), 1: (-1, -1, -1), 2: (-1, 1, 1), 3: (1, 1, -1)}[rotor]
    assert tuple(np.sign(wrench[1:])) == expected_signs
    assert abs(wrench[3]) == pytest.approx(PLATFORM.yaw_torque_coeff_m)


def test_normalized_action_mapping():
    actions = np.array([[-1, -1, -1, -1], [1, 1, 1, 1], [0, 0.5, -0.5, 0], [3, -3, 0, 0]])
    commands = controller.normalized_to_ctbr(actions, PLATFORM, np)
    assert commands[0] == pytest.approx([0.0, -15.0, -15.0, -3.0])
    assert commands[1] == pytest.approx([28.0, 15.0, 15.0, 3.0])
    assert commands[2] == pytest.approx([14.0, 7.5, -7.5, 0.0])
    assert commands[3] == pytest.approx([28.0, -15.0, 0.0, 0.0])
