"""The compiled mjquad.ctbr plugin: loading, errors, agreement with the array twin, and its
behaviour under mj_forward, resets, copies and mujoco.batch."""

import copy

import mujoco
import mujoco.batch
import numpy as np
import pytest

import mjquad  # noqa: F401  (loads the plugin)
from mjquad.quad.model import build_model, build_spec, quad_index
from mjquad.quad.params import load_platform
from mjquad.quad.plugin import PluginLibraryError, load_plugin, plugin_library_path
from mjquad.quad.twin import cpu_twin_substep

PLATFORM = load_platform()


def aggressive_commands(steps, timestep_s=0.002):
    """CTBR commands (steps, 4): thrust bursts beyond both limits, fast rate reversals beyond the
    rate limits, so the controller saturates."""
    t = np.arange(steps) * timestep_s
    hover = PLATFORM.hover_thrust_n
    thrust = np.select([t < 0.4, t < 0.7, t < 1.2, t < 1.5], [1.6 * hover, -1.0, 40.0, 0.6 * hover],
                       1.1 * hover)
    return np.stack([thrust, 18.0 * np.sin(9.0 * t), -16.0 * np.cos(6.0 * t),
                     4.0 * np.sign(np.sin(5.0 * t))], axis=-1)


@pytest.fixture(scope="module")
def cpu_model():
    model = build_model(platform=PLATFORM)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    return model


def test_import_registers_plugin_and_model_declares_instance(cpu_model):
    assert load_plugin().name.startswith("libmjquad_ctbr")
    assert cpu_model.nplugin == 1 and cpu_model.plugin_statenum[0] == 14
    assert list(cpu_model.actuator_plugin) == [0, 0, 0, 0]
    assert cpu_model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert cpu_model.opt.timestep == 0.002


def test_missing_library_error_names_the_folder(tmp_path):
    with pytest.raises(PluginLibraryError, match=str(tmp_path)):
        plugin_library_path(tmp_path)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("bogus_key", "1", "unrecognized attribute 'plugin:bogus_key'"),
        ("thrust_max_n", "-3", "config key 'thrust_max_n' = '-3'"),
        ("inertia_kgm2", "0.001 0.001", "config key 'inertia_kgm2' = '0.001 0.001'"),
        ("rate_gain_p_1_s", "20 20 x", "config key 'rate_gain_p_1_s' = '20 20 x'"),
    ],
)
def test_bad_config_key_or_value_is_a_clear_error(key, value, message):
    spec = build_spec(platform=PLATFORM)
    config = dict(spec.plugins[0].config)
    config[key] = value
    spec.plugins[0].config = config
    with pytest.raises(ValueError, match=message):
        spec.compile()


def test_plugin_equals_array_twin(cpu_model):
    """The C plugin and the NumPy twin (on the plugin-free model, same mj_step) agree to rounding."""
    twin_model = build_model(platform=PLATFORM, backend="mjx")
    twin_model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    plugin_data, twin_data = mujoco.MjData(cpu_model), mujoco.MjData(twin_model)
    index = quad_index(cpu_model)
    rotor_speed = np.full(4, PLATFORM.hover_rotor_speed_rad_s)
    drag = np.asarray(PLATFORM.drag_coeff_n_s_per_m)
    for command in aggressive_commands(1000):
        plugin_data.ctrl[list(index.actuator_ids)] = command
        mujoco.mj_step(cpu_model, plugin_data)
        rotor_speed = cpu_twin_substep(twin_model, twin_data, command, rotor_speed, drag, PLATFORM)
    assert np.abs(plugin_data.qpos - twin_data.qpos).max() < 1e-9
    assert np.abs(plugin_data.qvel - twin_data.qvel).max() < 1e-9
    assert np.abs(plugin_data.plugin_state[index.rotor_speed_slice] - rotor_speed).max() < 1e-6
    assert np.linalg.norm(plugin_data.qvel[:3]) > 5.0  # it did fly somewhere


def _run(model, data, commands, forward_first=False):
    for command in commands:
        data.ctrl[:] = command
        if forward_first:
            mujoco.mj_forward(model, data)
        mujoco.mj_step(model, data)
    return np.concatenate([data.qpos, data.qvel, data.plugin_state])


def test_forward_before_step_reset_and_copy_do_not_change_the_trajectory(cpu_model):
    commands = aggressive_commands(300)
    reference = _run(cpu_model, mujoco.MjData(cpu_model), commands)
    assert np.array_equal(_run(cpu_model, mujoco.MjData(cpu_model), commands, forward_first=True),
                          reference)
    data = mujoco.MjData(cpu_model)
    _run(cpu_model, data, commands[:100])
    duplicate = copy.copy(data)
    assert np.array_equal(_run(cpu_model, duplicate, commands[100:]), reference)
    assert np.array_equal(_run(cpu_model, data, commands[100:]), reference)
    mujoco.mj_resetData(cpu_model, data)
    assert data.plugin_state == pytest.approx(
        [PLATFORM.hover_rotor_speed_rad_s] * 4 + list(PLATFORM.drag_coeff_n_s_per_m)
        + [1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    assert np.array_equal(_run(cpu_model, data, commands), reference)


def test_drag_coefficients_in_plugin_state_are_per_simulation(cpu_model):
    data = mujoco.MjData(cpu_model)
    index = quad_index(cpu_model)
    data.qvel[index.qvel_slice][:3] = [3.0, 0.0, 0.0]
    data.plugin_state[index.drag_coeff_slice] = [0.5, 0.0, 0.0]
    data.ctrl[list(index.actuator_ids)] = [PLATFORM.hover_thrust_n, 0, 0, 0]
    mujoco.mj_forward(cpu_model, data)
    assert data.qfrc_passive[index.qvel_slice][:3] == pytest.approx([-1.5, 0.0, 0.0])


def test_batch_with_two_threads_matches_single_steps(cpu_model):
    nsim, steps = 6, 200
    commands = aggressive_commands(steps)
    scales = np.linspace(0.6, 1.2, nsim)
    batch = mujoco.batch.Batch(cpu_model, nsim=nsim, nthread=2)
    batch.reset()
    ctrl = batch.bind("ctrl")
    for command in commands:
        ctrl[:] = command * scales[:, None]
        batch.step()
    for sim in range(nsim):
        expected = _run(cpu_model, mujoco.MjData(cpu_model), commands * scales[sim])
        got = np.concatenate([batch.bind("qpos")[sim], batch.bind("qvel")[sim],
                              batch.bind("plugin_state")[sim]])
        assert np.array_equal(got, expected)
