"""Observation layout, depth pooling on a hand-made 12 x 12 grid, attitude conversions."""

import mujoco
import numpy as np
import pytest

from mjquad.task.observation import (
    block_ray_indices,
    build_observation,
    observation_block_rays,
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


def test_fine_pooling_takes_each_2x2_block_minimum_row_major():
    rows, cols = np.meshgrid(np.arange(12), np.arange(12), indexing="ij")
    # Distinct distances, smallest in each 2 x 2 block at its top-left ray this time.
    depths = (1.0 + rows * 12 + cols).reshape(144) * 0.05  # 0.05 .. 7.2 m
    blocks = observation_block_rays("depth_heading_fine")
    assert blocks.shape == (36, 4)
    assert blocks[7].tolist() == [26, 27, 38, 39]  # block row 1, column 1: ray rows 2-3, cols 2-3
    pooled, directions = pool_depths(depths, grid_directions(), 10.0, np, blocks)
    assert pooled.shape == (36,) and directions.shape == (36, 3)
    for block_row in range(6):
        for block_col in range(6):
            ray = 12 * (2 * block_row) + 2 * block_col
            assert pooled[6 * block_row + block_col] == pytest.approx(depths[ray])
            np.testing.assert_allclose(directions[6 * block_row + block_col],
                                       grid_directions()[ray])
    # The thesis's variants keep the 4 x 4 blocks of 3 x 3 rays.
    np.testing.assert_array_equal(observation_block_rays("depth_heading"), block_ray_indices(3))
    with pytest.raises(ValueError, match="5 rays a side does not divide"):
        block_ray_indices(5)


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


def _random_rotations(rng, count):
    quaternions = rng.normal(size=(count, 4))
    return rotation_matrix_from_quaternion(quaternions)


def _yaw_matrix(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_depth_heading_layout_is_depth_in_the_heading_frame():
    # A drone yawed by 0.7 rad and pitched by 0.2 rad: the heading is 0.7 rad.
    quaternion = np.array([np.cos(0.35), 0.0, 0.0, np.sin(0.35)])
    pitch = np.array([np.cos(0.1), 0.0, np.sin(0.1), 0.0])
    rotation = rotation_matrix_from_quaternion(quaternion) @ rotation_matrix_from_quaternion(pitch)
    position = np.array([[1.0, 2.0, 3.0]])
    velocity = np.array([[np.cos(0.7), np.sin(0.7), 0.25]]) * 2.0  # along the heading
    waypoint = position + np.array([[-np.sin(0.7), np.cos(0.7), 0.5]])  # 1 m to its left
    visible = position + np.array([[0.0, 0.0, -1.0]])
    depths = np.arange(16.0)[None, :]
    obs = build_observation("depth_heading", position, rotation[None], velocity, waypoint,
                            visible, depths)
    assert obs.shape == (1, 34) == (1, observation_size("depth_heading"))
    np.testing.assert_allclose(obs[0, 0:3], [2.0, 0.0, 0.5], atol=1e-12)
    expected_r = rotation_matrix_from_quaternion(pitch)  # roll/pitch only: R_psi^T R
    np.testing.assert_allclose(obs[0, 3:12], expected_r.reshape(9), atol=1e-12)
    assert obs[0, 6] == pytest.approx(0.0, abs=1e-12)  # yaw residual R'[1, 0]
    np.testing.assert_allclose(obs[0, 12:15], [0.0, 1.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(obs[0, 15:18], [0.0, 0.0, -1.0], atol=1e-12)
    np.testing.assert_allclose(obs[0, 18:34], np.arange(16.0))
    fine = build_observation("depth_heading_fine", position, rotation[None], velocity, waypoint,
                             visible, np.arange(36.0)[None, :])
    assert fine.shape == (1, 54) == (1, observation_size("depth_heading_fine"))
    np.testing.assert_allclose(fine[0, :18], obs[0, :18])
    np.testing.assert_allclose(fine[0, 18:54], np.arange(36.0))


@pytest.mark.parametrize("xp_name", ["numpy", "jax"])
def test_turning_the_world_leaves_depth_heading_unchanged(xp_name):
    """Every world vector and the attitude turned by one yaw about z: depth_heading stays (to
    1e-5, float32 on jax), depth does not."""
    rng = np.random.default_rng(11)
    count = 64
    rotation = _random_rotations(rng, count)
    position, velocity, waypoint, visible = (rng.normal(size=(count, 3)) * 5 for _ in range(4))
    depths = rng.uniform(0, 10, size=(count, 16))
    yaw = rng.uniform(-np.pi, np.pi, size=count)
    turn = np.stack([_yaw_matrix(a) for a in yaw])  # (N, 3, 3)

    def turned(v):
        return np.einsum("nij,nj->ni", turn, v)

    args = (position, rotation, velocity, waypoint, visible, depths)
    moved = (turned(position), turn @ rotation, turned(velocity), turned(waypoint),
             turned(visible), depths)
    if xp_name == "jax":
        import jax.numpy as xp
        args = tuple(xp.asarray(a, xp.float32) for a in args)
        moved = tuple(xp.asarray(a, xp.float32) for a in moved)
    else:
        xp = np
    before = np.asarray(build_observation("depth_heading", *args, xp=xp))
    after = np.asarray(build_observation("depth_heading", *moved, xp=xp))
    np.testing.assert_allclose(after, before, atol=1e-5 if xp_name == "jax" else 1e-9)
    world_before = np.asarray(build_observation("depth", *args, xp=xp))
    world_after = np.asarray(build_observation("depth", *moved, xp=xp))
    assert np.abs(world_after[:, :18] - world_before[:, :18]).max() > 1.0


def test_heading_of_a_vertical_body_x_comes_from_body_z():
    """Pitch +-90 deg (body x vertical): the heading is that of -sign(x_z) * body z, which is
    still turned by a turn of the world; the observation stays finite."""
    from mjquad.task.observation import heading_cos_sin

    for pitch in (np.pi / 2, -np.pi / 2):
        for yaw in (0.0, 1.0, -2.5):
            q_pitch = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])
            rotation = _yaw_matrix(yaw) @ rotation_matrix_from_quaternion(q_pitch)
            assert np.hypot(*rotation[:2, 0]) < 1e-12
            cos, sin = heading_cos_sin(rotation)
            assert cos == pytest.approx(np.cos(yaw), abs=1e-12)
            assert sin == pytest.approx(np.sin(yaw), abs=1e-12)
