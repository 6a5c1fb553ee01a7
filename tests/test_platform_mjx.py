"""C plugin (mj_step) vs the JAX twin on the plugin-free MJX model (mjx.step on CPU JAX)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import mjquad  # noqa: F401  (loads the plugin)
from mjquad.quad.model import build_model, quad_index
from mjquad.quad.params import load_platform
from mjquad.quad.twin import make_mjx_substep
from test_platform_plugin import aggressive_commands  # tests/ is on sys.path under pytest

PLATFORM = load_platform()
SECONDS = 2.0


def _attitude_error_deg(quat_a, quat_b):
    """Rotation angle (deg) between unit quaternions (..., 4); sign-insensitive."""
    dot = np.abs(np.sum(quat_a * quat_b, axis=-1)) / (
        np.linalg.norm(quat_a, axis=-1) * np.linalg.norm(quat_b, axis=-1))
    return np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))


def _plugin_trajectory(commands):
    model = build_model(platform=PLATFORM)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    data = mujoco.MjData(model)
    index = quad_index(model)
    qpos = []
    for command in commands:
        data.ctrl[list(index.actuator_ids)] = command
        mujoco.mj_step(model, data)
        qpos.append(data.qpos[index.qpos_slice].copy())
    return np.array(qpos), data.plugin_state[index.rotor_speed_slice].copy()


def _twin_trajectory(commands):
    model = build_model(platform=PLATFORM, backend="mjx")
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    index = quad_index(model)
    mjx_model = mjx.put_model(model)
    substep = make_mjx_substep(model, PLATFORM)
    drag = jnp.asarray(PLATFORM.drag_coeff_n_s_per_m)

    @jax.jit
    def rollout(data, rotor_speed, commands):
        def body(carry, command):
            data, rotor_speed = carry
            data, rotor_speed = substep(mjx_model, data, command, rotor_speed, drag)
            return (data, rotor_speed), data.qpos[index.qpos_slice]
        (_, rotor_speed), qpos = jax.lax.scan(body, (data, rotor_speed), commands)
        return qpos, rotor_speed

    data = mjx.put_data(model, mujoco.MjData(model))
    qpos, rotor_speed = rollout(data, jnp.full(4, PLATFORM.hover_rotor_speed_rad_s),
                                jnp.asarray(commands))
    return np.asarray(qpos), np.asarray(rotor_speed)


def test_plugin_and_jax_twin_agree_over_aggressive_sequence():
    commands = aggressive_commands(round(SECONDS / 0.002))
    with jax.enable_x64(True):
        twin_qpos, twin_rotor_speed = _twin_trajectory(commands)
    plugin_qpos, plugin_rotor_speed = _plugin_trajectory(commands)
    position_error_m = np.linalg.norm(plugin_qpos[:, :3] - twin_qpos[:, :3], axis=-1).max()
    attitude_error_deg = _attitude_error_deg(plugin_qpos[:, 3:7], twin_qpos[:, 3:7]).max()
    assert position_error_m < 1e-3
    assert attitude_error_deg < 0.1
    assert plugin_rotor_speed == pytest.approx(twin_rotor_speed, rel=1e-6)
    # the sequence is aggressive: metres travelled and large attitude changes
    assert np.linalg.norm(plugin_qpos[-1, :3] - plugin_qpos[0, :3]) > 1.0
    assert _attitude_error_deg(plugin_qpos[0, 3:7], plugin_qpos[:, 3:7]).max() > 90.0
