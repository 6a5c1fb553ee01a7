"""Sensor models (mjquad.task.sensors): config errors, NumPy == jax.numpy on the same random
numbers, the noise statistics against the configured values on the CPU env, the depth held
between updates, and the same on the MJX env."""

import dataclasses

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjquad  # noqa: F401  (registers the IDs)
from mjquad.task.config import TaskConfigError, default_task_config
from mjquad.task.observation import (
    build_observation,
    heading_cos_sin,
    observation_block_rays,
    pool_depths,
    rotation_matrix_from_quaternion,
)
from mjquad.task.sensors import (SensorDraws, draw_sensor_noise, noisy_depths,
                                 rotation_from_axis_angle, sense)

NOISE = dict(velocity_noise_std_mps=0.2, attitude_noise_std_rad=0.05,
             depth_noise_std_fraction=0.05, depth_dropout_probability=0.1)


@pytest.mark.parametrize("field, value, message", [
    ("depth_noise_std_fraction", -0.1, "depth_noise_std_fraction must be a finite number >= 0, got -0.1"),
    ("velocity_noise_std_mps", float("nan"), "velocity_noise_std_mps must be a finite number >= 0, got nan"),
    ("attitude_noise_std_rad", -1.0, "attitude_noise_std_rad must be a finite number >= 0, got -1.0"),
    ("depth_dropout_probability", 1.5, "depth_dropout_probability must be in [0, 1], got 1.5"),
    ("depth_rate_hz", -10.0, "depth_rate_hz must be a finite number > 0, got -10.0"),
    ("depth_rate_hz", 30.0, "depth_rate_hz = 30.0 must divide the control rate 1 / control_dt_s = "
                            "100 Hz a whole number of times (it is 3.33333 times)"),
    ("depth_rate_hz", 200.0, "(it is 0.5 times)"),
])
def test_bad_sensor_settings_name_the_field_and_value(field, value, message):
    with pytest.raises(TaskConfigError) as error:
        default_task_config(**{field: value})
    assert message in str(error.value)


def test_defaults_are_off_and_the_rate_gives_whole_steps():
    config = default_task_config()
    assert not config.has_sensor_models and config.depth_update_every_steps == 1
    assert default_task_config(depth_rate_hz=25.0).depth_update_every_steps == 4
    assert default_task_config(depth_rate_hz=25.0).has_sensor_models
    assert default_task_config(depth_rate_hz=100.0).depth_update_every_steps == 1


def test_rotation_from_axis_angle_matches_a_quarter_turn_and_stays_orthonormal():
    np.testing.assert_allclose(rotation_from_axis_angle(np.array([0.0, 0.0, np.pi / 2])),
                               [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    vectors = np.random.default_rng(0).normal(scale=0.3, size=(100, 3))
    vectors[0] = [1e-6, 0.0, 0.0]  # the series branch
    rotations = rotation_from_axis_angle(vectors)
    np.testing.assert_allclose(rotations @ np.swapaxes(rotations, -1, -2),
                               np.broadcast_to(np.eye(3), (100, 3, 3)), atol=1e-12)
    angles = np.arccos(np.clip((np.trace(rotations, axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    np.testing.assert_allclose(angles[1:], np.linalg.norm(vectors[1:], axis=-1), atol=1e-6)


def test_noisy_depths_statistics():
    rng = np.random.default_rng(1)
    depths = np.full((200, 144), 4.0)
    depths[:, 0] = -1.0  # a miss reads the range
    draws = draw_sensor_noise(rng, 200)
    read = noisy_depths(depths, draws, 0.05, 0.1, 10.0)
    dropped = read[:, 1:] == 10.0
    assert abs(dropped.mean() - 0.1) < 0.01  # 28,600 rays
    ratio = read[:, 1:][~dropped] / 4.0
    assert abs(ratio.mean() - 1.0) < 0.002 and abs(ratio.std() - 0.05) < 0.002
    assert np.all(read[:, 0] == 10.0)


def _cpu_state(config_overrides, num_envs=256):
    env = gymnasium.make_vec("MjQuad-Forest-v0", num_envs=num_envs, eval_mode=True,
                             vectorization_mode="vector_entry_point", nthread=1, **config_overrides)
    obs, _ = env.reset(seed=0)
    return env, obs


def test_numpy_and_jax_apply_the_same_noise_to_the_same_numbers():
    env, truth = _cpu_state({}, num_envs=8)
    runner = env.unwrapped.runner
    config = dataclasses.replace(runner.config, depth_rate_hz=50.0, **NOISE)
    draws = draw_sensor_noise(np.random.default_rng(2), 8)
    held = np.random.default_rng(3).uniform(0, 10, (8, 16))
    steps = np.array([0, 1, 2, 3, 0, 1, 2, 3])
    directions = runner.world.context.ray_directions_body
    obs_np, pooled_np = sense(config, truth, runner.depths_m, held, steps, draws, directions)
    obs_jax, pooled_jax = sense(config, jnp.asarray(truth), jnp.asarray(runner.depths_m, jnp.float32),
                                jnp.asarray(held, jnp.float32), jnp.asarray(steps),
                                SensorDraws(*(jnp.asarray(d, jnp.float32) for d in draws)),
                                jnp.asarray(directions, jnp.float32), jnp)
    np.testing.assert_allclose(np.asarray(obs_jax), obs_np, atol=2e-5)
    np.testing.assert_allclose(np.asarray(pooled_jax), pooled_np, atol=2e-5)
    # Odd steps (depth at 50 Hz) hold the given image; even ones show a new, noisy one.
    np.testing.assert_array_equal(obs_np[1::2, 18:34], held[1::2].astype(np.float32))
    assert np.all(obs_np[0::2, 18:34] != held[0::2].astype(np.float32))
    env.close()


@pytest.mark.parametrize("variant", ["depth_heading", "depth_heading_fine"])
def test_heading_observations_are_the_ones_of_the_noisy_state(variant):
    """The sensor models on a heading-frame observation equal the observation built from the
    noisy state: world velocity v + R_psi n and attitude R P, heading and all."""
    rng = np.random.default_rng(5)
    n = 6
    rotation = rotation_matrix_from_quaternion(rng.normal(size=(n, 4)) * [4.0, 1.0, 1.0, 4.0])
    position, velocity = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)) * 5.0
    waypoint, visible = rng.normal(size=(n, 3)) * 3.0, rng.normal(size=(n, 3)) * 3.0
    blocks = observation_block_rays(variant).shape[0]
    depths = rng.uniform(0.5, 12.0, (n, 144))
    directions = np.tile([1.0, 0.0, 0.0], (144, 1))
    pooled, _ = pool_depths(depths, directions, 10.0, np, observation_block_rays(variant))
    truth = build_observation(variant, position, rotation, velocity, waypoint, visible, pooled)
    config = default_task_config(observation=variant, velocity_noise_std_mps=0.3,
                                 attitude_noise_std_rad=0.2)
    draws = draw_sensor_noise(np.random.default_rng(6), n)
    sensed, _ = sense(config, truth, depths, np.zeros((n, blocks)), np.zeros(n, int), draws,
                      directions)
    perturbation = rotation_from_axis_angle(0.2 * draws.attitude_normal)
    cos, sin = heading_cos_sin(rotation)
    # n is drawn in the true heading frame: R_psi n in the world.
    noise = 0.3 * draws.velocity_normal
    noise_world = np.stack([cos * noise[:, 0] - sin * noise[:, 1],
                            sin * noise[:, 0] + cos * noise[:, 1], noise[:, 2]], axis=-1)
    expected = build_observation(variant, position, rotation @ perturbation, velocity + noise_world,
                                 waypoint, visible, pooled)
    np.testing.assert_allclose(sensed, expected, atol=1e-12)
    np.testing.assert_allclose(sensed[:, 6], 0.0, atol=1e-12)  # the yaw residual stays zero
    on_jax, _ = sense(config, jnp.asarray(truth), jnp.asarray(depths), jnp.zeros((n, blocks)),
                      jnp.zeros(n, int), SensorDraws(*(jnp.asarray(d) for d in draws)),
                      jnp.asarray(directions), jnp)
    np.testing.assert_allclose(np.asarray(on_jax), sensed, atol=1e-5)
    assert np.abs(sensed[:, 12:18] - truth[:, 12:18]).max() > 1e-3  # the yaw error turned them


def test_a_yaw_error_turns_the_heading_frame_vectors_back():
    # A level drone heading along world x, a pure yaw error of 0.1 rad (about body z): its
    # heading frame turns by 0.1, so a velocity and a waypoint along x read turned by -0.1.
    config = default_task_config(observation="depth_heading", attitude_noise_std_rad=0.1)
    truth = build_observation("depth_heading", np.zeros((1, 3)), np.eye(3)[None],
                              np.array([[2.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 0.5]]),
                              np.array([[0.0, 3.0, 0.0]]), np.full((1, 16), 10.0))
    draws = SensorDraws(np.zeros((1, 144)), np.ones((1, 144)), np.zeros((1, 3)),
                        np.array([[0.0, 0.0, 1.0]]))
    sensed, _ = sense(config, truth, np.full((1, 144), -1.0), np.zeros((1, 16)), np.zeros(1, int),
                      draws, np.tile([1.0, 0.0, 0.0], (144, 1)))
    c, s = np.cos(0.1), np.sin(0.1)
    np.testing.assert_allclose(sensed[0, 0:3], [2.0 * c, -2.0 * s, 0.0], atol=1e-12)
    np.testing.assert_allclose(sensed[0, 3:12], np.eye(3).reshape(9), atol=1e-12)
    np.testing.assert_allclose(sensed[0, 12:15], [c, -s, 0.5], atol=1e-12)
    np.testing.assert_allclose(sensed[0, 15:18], [3.0 * s, 3.0 * c, 0.0], atol=1e-12)
    np.testing.assert_allclose(sensed[0, 18:34], 10.0)


def test_cpu_env_noise_has_the_configured_std():
    _, truth = _cpu_state({}, num_envs=256)
    env, observed = _cpu_state(NOISE, num_envs=256)
    # Every run starts at rest at the track start: the observed velocity is the noise alone.
    np.testing.assert_array_equal(truth[:, 0:3], 0.0)
    assert abs(observed[:, 0:3].std() / 0.2 - 1.0) < 0.1  # 768 samples
    assert abs(observed[:, 0:3].mean()) < 0.03
    # Attitude: the angle of R_true^T R_observed has E[angle^2] = 3 std^2 for per-axis noise.
    rotation_true = truth[:, 3:12].reshape(-1, 3, 3).astype(np.float64)
    rotation_seen = observed[:, 3:12].reshape(-1, 3, 3).astype(np.float64)
    delta = np.swapaxes(rotation_true, -1, -2) @ rotation_seen
    angle = np.arccos(np.clip((np.trace(delta, axis1=-2, axis2=-1) - 1) / 2, -1, 1))
    assert abs(np.sqrt(np.mean(angle ** 2)) / (np.sqrt(3) * 0.05) - 1.0) < 0.1
    # Positions relative to waypoint and visible point are not sensor readings: unchanged.
    np.testing.assert_array_equal(observed[:, 12:18], truth[:, 12:18])
    # Min-pooling noisy rays moves a block by about the noise (a block whose only near ray
    # dropped out reads further: the dropouts), within [0, range].
    relative = np.abs(observed[:, 18:34] / truth[:, 18:34] - 1.0)
    assert 0.01 < np.median(relative) < 0.05
    assert observed[:, 18:34].min() >= 0.0 and observed[:, 18:34].max() <= 10.0
    assert np.mean(observed[:, 18:34] != truth[:, 18:34]) > 0.5
    env.close()


def test_cpu_env_holds_the_depth_between_updates_and_dropouts_read_the_range():
    env = gymnasium.make("MjQuad-Forest-v0", eval_mode=True, depth_rate_hz=25.0,
                         depth_noise_std_fraction=0.05)
    obs, _ = env.reset(seed=0)
    depths = [obs[18:34]]
    for _ in range(8):
        obs, *_ = env.step(np.array([-0.4, 0.0, 0.0, 0.0]))
        depths.append(obs[18:34])
    for step in (1, 2, 3):
        np.testing.assert_array_equal(depths[step], depths[0])
        np.testing.assert_array_equal(depths[4 + step], depths[4])
    assert np.any(depths[4] != depths[0]) and np.any(depths[8] != depths[4])
    env.close()
    blind = gymnasium.make("MjQuad-Forest-v0", eval_mode=True, depth_dropout_probability=1.0)
    obs, _ = blind.reset(seed=0)
    np.testing.assert_array_equal(obs[18:34], 10.0)
    blind.close()


def test_mjx_env_noise_statistics_and_depth_hold():
    from mjquad.backends.mjx import make_env

    clean = make_env("MjQuad-Forest-v0", eval_mode=True, randomize_drag=False)
    noisy = make_env("MjQuad-Forest-v0", eval_mode=True, randomize_drag=False, depth_rate_hz=50.0,
                     **NOISE)
    keys = jax.random.split(jax.random.PRNGKey(0), 128)
    truth = jax.jit(jax.vmap(clean.reset))(keys).obs
    state = jax.jit(jax.vmap(noisy.reset))(keys)
    observed = np.asarray(state.obs)
    np.testing.assert_array_equal(np.asarray(truth)[:, 0:3], 0.0)
    assert abs(observed[:, 0:3].std() / 0.2 - 1.0) < 0.12  # 384 samples
    np.testing.assert_allclose(observed[:, 12:18], np.asarray(truth)[:, 12:18], atol=1e-6)
    np.testing.assert_array_equal(np.asarray(state.info["held_depths_m"])[:, 0], observed[:, 18:34])
    # One step at 50 Hz depth: the image is held; the velocity gets fresh noise.
    stepped = jax.jit(jax.vmap(noisy.step))(state, jnp.zeros((128, 4)).at[:, 0].set(-0.4))
    np.testing.assert_array_equal(np.asarray(stepped.obs)[:, 18:34], observed[:, 18:34])
    assert np.all(np.asarray(stepped.obs)[:, 0:3] != observed[:, 0:3])
