"""Randomized true dynamics (mjquad.task.dynamics_randomization): config errors, draws within
their ranges, the plugin's scaled dynamics (analytic sink rate, the array twin), nominal values
fly bit for bit as the default task, and CPU == MJX at the same drawn dynamics."""

import gymnasium
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import mjquad  # noqa: F401  (registers the IDs, loads the plugin)
from mjquad.quad.model import build_model, quad_index
from mjquad.quad.params import load_platform
from mjquad.quad.twin import cpu_twin_substep
from mjquad.task.config import TaskConfigError, default_task_config
from mjquad.task.dynamics_randomization import NUM_UNIFORMS, draw_dynamics, nominal_dynamics
from test_platform_plugin import aggressive_commands  # tests/ is on sys.path under pytest

PLATFORM = load_platform()
TASK = dict(eval_mode=True, randomize_drag=False)
RANGES = dict(mass_randomization_fraction=0.3, inertia_randomization_fraction=0.2,
              thrust_coeff_randomization_fraction=0.1,
              motor_time_constant_randomization_fraction=0.4, wind_force_max_n=2.0)


@pytest.mark.parametrize("name", ["mass_randomization_fraction", "inertia_randomization_fraction",
                                  "thrust_coeff_randomization_fraction",
                                  "motor_time_constant_randomization_fraction"])
@pytest.mark.parametrize("value", [-0.1, 1.0, 1.5, float("nan"), True, "0.1"])
def test_bad_fraction_names_the_field_and_value(name, value):
    with pytest.raises(TaskConfigError, match=rf"^task config: {name} must be a number in "
                                              rf"\[0, 1\), got {value!r}$".replace("(", r"\(")):
        default_task_config(**{name: value})


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_bad_wind_names_the_field_and_value(value):
    with pytest.raises(TaskConfigError, match=rf"^task config: wind_force_max_n must be a finite "
                                              rf"number >= 0, got {value!r}$"):
        default_task_config(wind_force_max_n=value)


def test_default_task_draws_no_dynamics():
    assert not default_task_config().randomizes_dynamics
    assert default_task_config(wind_force_max_n=0.5).randomizes_dynamics


@pytest.mark.parametrize("xp", [np, jnp])
def test_draws_stay_in_their_ranges_and_fill_them(xp):
    config = default_task_config(**RANGES)
    uniforms = np.random.default_rng(0).random((20000, NUM_UNIFORMS))
    dynamics = np.asarray(draw_dynamics(config, xp.asarray(uniforms), xp))
    fractions = np.array([0.3, 0.2, 0.1, 0.4])
    factors = dynamics[:, 0:4]
    assert np.all(factors >= 1 - fractions - 1e-6) and np.all(factors <= 1 + fractions + 1e-6)
    np.testing.assert_allclose(factors.min(0), 1 - fractions, atol=0.001)
    np.testing.assert_allclose(factors.max(0), 1 + fractions, atol=0.001)
    np.testing.assert_allclose(factors.mean(0), 1.0, atol=0.01)
    wind = np.linalg.norm(dynamics[:, 4:7], axis=-1)
    assert np.all(dynamics[:, 6] == 0.0) and wind.max() <= 2.0 + 1e-6 and wind.max() > 1.99
    np.testing.assert_allclose(wind.mean(), 1.0, atol=0.02)  # magnitude uniform in [0, 2] N
    np.testing.assert_allclose(dynamics[:, 4:6].mean(0), 0.0, atol=0.03)  # no preferred heading


def test_cpu_and_mjx_resets_draw_within_ranges():
    from mjquad.backends.mjx import make_env

    config = default_task_config(**RANGES)
    env = gymnasium.make_vec("MjQuad-Forest-v0", num_envs=64, vectorization_mode="vector_entry_point",
                             config=config)
    env.reset(seed=0)
    cpu = env.unwrapped.runner.dynamics.copy()
    index = env.unwrapped.physics.index
    np.testing.assert_array_equal(env.unwrapped.physics.batch.bind("plugin_state")[
        :, index.dynamics_slice], cpu)  # what the plugin flies
    env.close()
    mjx_env = make_env("MjQuad-Forest-v0", config=config)
    keys = jax.random.split(jax.random.PRNGKey(0), 64)
    mjx = np.asarray(jax.vmap(mjx_env._start_dynamics)(keys))
    for draws in (cpu, mjx):
        assert np.all(np.abs(draws[:, 0:4] - 1) <= np.array([0.3, 0.2, 0.1, 0.4]) + 1e-6)
        assert np.all(np.linalg.norm(draws[:, 4:7], axis=-1) <= 2.0 + 1e-6)
        assert np.unique(draws[:, 0]).size == 64  # one draw per environment


def _plugin_flight(commands, dynamics, drag=None):
    model = build_model(platform=PLATFORM)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    data = mujoco.MjData(model)
    index = quad_index(model)
    data.plugin_state[index.dynamics_slice] = dynamics
    if drag is not None:
        data.plugin_state[index.drag_coeff_slice] = drag
    qpos = [data.qpos[index.qpos_slice].copy()]
    for command in commands:
        data.ctrl[list(index.actuator_ids)] = command
        mujoco.mj_step(model, data)
        qpos.append(data.qpos[index.qpos_slice].copy())
    return np.array(qpos)  # (steps + 1, 7) from the start


def test_heavier_drone_sinks_at_the_analytic_rate():
    # hover command, nominal rotors at hover speed: thrust m g acts on a mass 1.25 m, no drag
    steps = 50  # 0.1 s of 2 ms steps
    command = [PLATFORM.hover_thrust_n, 0.0, 0.0, 0.0]
    qpos = _plugin_flight([command] * steps, [1.25, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0], [0.0] * 3)
    g, t = PLATFORM.gravity_m_s2, steps * 0.002
    assert qpos[-1, 2] - qpos[0, 2] == pytest.approx(-0.5 * (g - g / 1.25) * t**2, rel=1e-6)
    # a wind of 0.5 N along y pushes the same mass 0.5 / (1.25 m) m/s^2
    qpos = _plugin_flight([command] * steps, [1.25, 1.0, 1.0, 1.0, 0.0, 0.5, 0.0], [0.0] * 3)
    assert qpos[-1, 1] - qpos[0, 1] == pytest.approx(0.5 * 0.5 / (1.25 * PLATFORM.mass_kg) * t**2, rel=1e-6)


def test_plugin_and_array_twin_agree_at_drawn_dynamics():
    dynamics = np.array([1.2, 0.85, 0.93, 1.3, 0.8, -0.6, 0.0])
    commands = aggressive_commands(1000)  # 2 s
    plugin = _plugin_flight(commands, dynamics)
    model = build_model(platform=PLATFORM, backend="mjx")
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    data = mujoco.MjData(model)
    index = quad_index(model)
    rotor = np.full(4, PLATFORM.hover_rotor_speed_rad_s)
    twin = [data.qpos[index.qpos_slice].copy()]
    for command in commands:
        rotor = cpu_twin_substep(model, data, command, rotor, PLATFORM.drag_coeff_n_s_per_m,
                                 PLATFORM, dynamics)
        twin.append(data.qpos[index.qpos_slice].copy())
    twin = np.array(twin)
    assert np.linalg.norm(plugin[:, :3] - twin[:, :3], axis=-1).max() < 1e-3
    nominal = _plugin_flight(commands, nominal_dynamics(1)[0])
    assert np.linalg.norm(plugin[-1, :3] - nominal[-1, :3]) > 0.5  # the dynamics matter


def _actions(steps):
    rng = np.random.default_rng(5)
    return np.clip(rng.normal([-0.3, 0, 0, 0], 0.3, (steps, 4)), -1, 1)


def _cpu_flight(actions, dynamics=None, **task):
    env = gymnasium.make("MjQuad-Forest-v0", **TASK, **task)
    obs, _ = env.reset(seed=3)
    runner = env.unwrapped.runner
    if dynamics is not None:
        runner.set_dynamics(np.array([0]), np.asarray(dynamics)[None])
    observations = [obs]
    for action in actions:
        observations.append(env.step(action)[0])
    env.close()
    return np.array(observations)


def test_nominal_dynamics_fly_the_default_task_bit_for_bit():
    actions = _actions(20)
    np.testing.assert_array_equal(_cpu_flight(actions, nominal_dynamics(1)[0]),
                                  _cpu_flight(actions))


def test_mjx_matches_the_cpu_at_the_same_drawn_dynamics():
    from mjquad.backends.mjx import make_env

    env = make_env("MjQuad-Forest-v0", **TASK, **RANGES)
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    dynamics = np.asarray(state.info["dynamics"], dtype=np.float64)
    assert np.all(np.abs(dynamics[0:4] - 1) > 0.01)  # the comparison tests drawn values
    actions = _actions(30)
    step = jax.jit(env.step)
    observations = [np.asarray(state.obs)]
    for action in actions:
        state = step(state, jnp.asarray(action, jnp.float32))
        observations.append(np.asarray(state.obs))
    cpu = _cpu_flight(actions, dynamics, **RANGES)
    mjx_obs = np.array(observations)
    np.testing.assert_allclose(mjx_obs[:, 0:3], cpu[:, 0:3], atol=1e-3)  # velocity, m/s
    np.testing.assert_allclose(mjx_obs[:, 3:12], cpu[:, 3:12], atol=3e-4)  # attitude
    nominal = _cpu_flight(actions)
    assert np.max(np.abs(cpu[-1, 0:3] - nominal[-1, 0:3])) > 0.05  # the draw changed the flight
