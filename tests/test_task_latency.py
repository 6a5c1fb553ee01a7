"""Control latency (mjquad.task.latency): config errors, the delay buffer, a delayed CPU flight
equals the undelayed one fed hover first, and CPU == MJX at the same delay."""

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjquad  # noqa: F401  (registers the IDs)
from mjquad.task.config import TaskConfigError, default_task_config
from mjquad.task.latency import delayed_actions, hover_action, initial_action_buffer

TASK = dict(eval_mode=True, randomize_drag=False)


@pytest.mark.parametrize("value", [-1, 1.5, True, "2"])
def test_bad_latency_names_the_field_and_value(value):
    with pytest.raises(TaskConfigError, match=rf"control_latency_max_steps must be an int >= 0 "
                                              rf"\(control steps of 0.01 s\), got {value!r}"):
        default_task_config(control_latency_max_steps=value)


def test_buffer_delivers_each_action_latency_steps_late():
    platform = gymnasium.make("MjQuad-Forest-v0").unwrapped.world.platform
    buffer = initial_action_buffer(platform, 2, 3)  # envs with latency 0, 1, 2
    latency = np.array([0, 1, 2])
    applied = []
    for step in range(4):
        actions = np.full((3, 4), float(step))
        out, buffer = delayed_actions(buffer, actions, latency)
        applied.append(out[:, 0])
    hover = hover_action(platform)[0]
    # Collective thrust of the weight: 2 m g / f_max - 1 in the normalized action.
    assert hover == pytest.approx(2 * platform.mass_kg * platform.gravity_m_s2
                                  / platform.collective_thrust_max_n - 1, rel=1e-12)
    np.testing.assert_allclose(np.array(applied), [[0, hover, hover], [1, 0, hover], [2, 1, 0],
                                                   [3, 2, 1]])


def _actions(steps):
    rng = np.random.default_rng(5)
    return np.clip(rng.normal([-0.3, 0, 0, 0], 0.3, (steps, 4)), -1, 1)


def _cpu_flight(actions, latency=None, **task):
    env = gymnasium.make("MjQuad-Forest-v0", **TASK, **task)
    obs, _ = env.reset(seed=3)
    runner = env.unwrapped.runner
    if latency is not None:
        runner.latency_steps[0] = latency  # the delay MJX drew, to compare both backends
    drawn = int(runner.latency_steps[0])
    observations = [obs]
    for action in actions:
        observations.append(env.step(action)[0])
    env.close()
    return np.array(observations), drawn


def test_delayed_cpu_flight_equals_the_undelayed_one_fed_hover_first():
    actions = _actions(12)
    delayed, latency = _cpu_flight(actions, control_latency_max_steps=3)
    assert latency == 2  # seed 3's draw from 0..3
    platform = gymnasium.make("MjQuad-Forest-v0").unwrapped.world.platform
    shifted = np.concatenate([np.tile(hover_action(platform), (latency, 1)), actions[:-latency]])
    undelayed, _ = _cpu_flight(shifted)
    np.testing.assert_array_equal(delayed, undelayed)
    assert np.max(np.abs(delayed[-1, 0:3] - _cpu_flight(actions)[0][-1, 0:3])) > 0.01


def test_mjx_latency_matches_the_cpu_at_the_same_delay():
    from mjquad.backends.mjx import make_env

    env = make_env("MjQuad-Forest-v0", control_latency_max_steps=3, **TASK)
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    latency = int(state.info["latency_steps"])
    assert latency > 0, "key 1 must draw a delay for the comparison to test one"
    assert state.info["action_buffer"].shape == (4, 4)
    actions = _actions(8)
    step = jax.jit(env.step)
    observations = [np.asarray(state.obs)]
    for action in actions:
        state = step(state, jnp.asarray(action, jnp.float32))
        observations.append(np.asarray(state.obs))
    cpu, _ = _cpu_flight(actions, latency=latency, control_latency_max_steps=3)
    mjx_obs = np.array(observations)
    np.testing.assert_allclose(mjx_obs[:, 0:3], cpu[:, 0:3], atol=1e-3)  # velocity, m/s
    np.testing.assert_allclose(mjx_obs[:, 3:12], cpu[:, 3:12], atol=3e-4)  # attitude
    assert np.max(np.abs(cpu[-1, 0:3])) > 0.02  # the drone moved: the comparison means something
