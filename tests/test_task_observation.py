"""Observation layout, depth pooling on a hand-made 12 x 12 grid, attitude conversions."""

import mujoco
import numpy as np
import pytest

from mjquad.task.observation import (
    build_observation,
    observation_size,
    pool_depths,
    rotation_matrix_from_quaternion,
    yaw_quaternion,
)


def grid_directions():
    """(144, 3) placeholder unit directions: ray k points along a vector tagged by k."""
    k = np.arange(144.0)
    directions = np.stack([np.ones(144), k / 144.0, -k / 288.0], axis=-1)
    return directions / np.linalg.norm(directions, axis=-1, keepdims=True)


def test_pooling_takes_each_3x3_block_minimum_row_major():
    rows, cols = np.meshgrid(np.arange(12), np.arange(12), indexing="ij")
    # Distinct distances, smallest in each block at its bottom-right ray.
    depths = (150.0 - rows * 12 - cols).reshape(144) * 0.05  # 0.35 .. 7.5 m
    pooled, directions = pool_depths(depths, grid_directions(), max_range_m=10.0)
    assert pooled.shape == (16,) and directions.shape == (16, 3)
    for block_row in range(4):
        for block_col in range(4):
            r, c = 3 * block_row + 2, 3 * block_col + 2
            block = 4 * block_row + block_col
            assert pooled[block] == pytest.approx(depths[12 * r + c])
            np.testing.assert_allclose(directions[block], grid_directions()[12 * r + c])


def test_misses_read_max_range_and_far_hits_are_clipped():
    depths = np.full((2, 144), -1.0)  # MuJoCo's "no hit"
    depths[1, :] = 25.0
    depths[1, 12 * 4 + 7] = 3.0  # block (1, 2)
    pooled, _ = pool_depths(depths, grid_directions(), max_range_m=10.0)
    np.testing.assert_array_equal(pooled[0], np.full(16, 10.0))
    expected = np.full(16, 10.0)
    expected[4 * 1 + 2] = 3.0
    np.testing.assert_array_equal(pooled[1], expected)


def test_observation_layout_of_each_variant():
    position = np.array([[1.0, 2.0, 3.0]])
    velocity = np.array([[0.5, -0.5, 0.25]])
    rotation = rotation_matrix_from_quaternion(yaw_quaternion(np.array([0.3])))
    waypoint = np.array([[4.0, 2.0, 3.5]])
    visible = np.array([[2.0, 1.0, 3.0]])
    depths = np.arange(16.0)[None, :]
    obs = build_observation("depth", position, rotation, velocity, waypoint, visible, depths)
    assert obs.shape == (1, 34) == (1, observation_size("depth"))
    np.testing.assert_allclose(obs[0, 0:3], velocity[0])
    np.testing.assert_allclose(obs[0, 3:12], rotation[0].reshape(9))
    np.testing.assert_allclose(obs[0, 12:15], [3.0, 0.0, 0.5])
    np.testing.assert_allclose(obs[0, 15:18], [1.0, -1.0, 0.0])
    np.testing.assert_allclose(obs[0, 18:34], np.arange(16.0))
    no_depth = build_observation("no_depth", position, rotation, velocity, waypoint, visible, depths)
    np.testing.assert_allclose(no_depth, obs[:, :18])
    privileged = build_observation("privileged", position, rotation, velocity, waypoint, visible,
                                   depths)
    assert privileged.shape == (1, 21)
    np.testing.assert_allclose(privileged[0, :3], position[0])
    np.testing.assert_allclose(privileged[0, 3:], obs[0, :18])


def test_rotation_matrix_matches_mujoco_and_columns_are_body_axes():
    rng = np.random.default_rng(3)
    quaternions = rng.normal(size=(20, 4))
    ours = rotation_matrix_from_quaternion(quaternions)
    for q, rotation in zip(quaternions, ours):
        expected = np.zeros(9)
        mujoco.mju_quat2Mat(expected, q / np.linalg.norm(q))
        np.testing.assert_allclose(rotation.reshape(9), expected, atol=1e-12)
    yaw90 = rotation_matrix_from_quaternion(yaw_quaternion(np.pi / 2))
    np.testing.assert_allclose(yaw90[:, 0], [0.0, 1.0, 0.0], atol=1e-12)  # body x -> world y
