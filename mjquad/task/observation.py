"""The policy's observation (thesis §4.1.5), written once for NumPy and jax.numpy.

Layouts by variant (all vectors in the world frame, as in the thesis; positions relative to the
drone point from the drone to the target, m; velocity m/s):

  depth (34):      [0:3] velocity | [3:12] rotation matrix | [12:15] next waypoint - position |
                   [15:18] furthest visible guiding-path point - position | [18:34] 16 depths (m)
  no_depth (18):   the first 18 values of `depth`
  privileged (21): [0:3] absolute position (m) | [3:21] the first 18 values of `depth`
                   (the minimum-time RL baseline: full position, no depth, no yaw constraint)

The rotation matrix R maps body-frame vectors to the world frame and is stored row-major
(R[0,0], R[0,1], R[0,2], R[1,0], ...), so its columns are the body axes in the world frame.
The world frame is kept (rather than the body frame) to match the thesis; R carries the attitude.

Depth: the 12 x 12 body-frame ray grid (row-major) is split into 4 x 4 blocks of 3 x 3 rays;
each block gives its smallest distance, clipped to the maximum range (a ray that hits nothing,
distance < 0 from MuJoCo, reads the maximum range). The 16 values are ordered row-major over
the blocks.
"""

from __future__ import annotations

import numpy as np

from mjquad.quad.controller import quat_to_rotation
from mjquad.task.config import ObservationVariant

DEPTH_GRID_SIZE = 12  # rays per side of the depth grid
DEPTH_POOL_SIZE = 3  # rays per side of one pooled block
POOLED_GRID_SIZE = DEPTH_GRID_SIZE // DEPTH_POOL_SIZE  # 4
NUM_RAYS = DEPTH_GRID_SIZE * DEPTH_GRID_SIZE  # 144
NUM_POOLED = POOLED_GRID_SIZE * POOLED_GRID_SIZE  # 16

OBSERVATION_SIZES = {
    ObservationVariant.DEPTH: 18 + NUM_POOLED,
    ObservationVariant.NO_DEPTH: 18,
    ObservationVariant.PRIVILEGED: 21,
}


def observation_size(variant) -> int:
    """Length of the observation vector of `variant`."""
    return OBSERVATION_SIZES[ObservationVariant(variant)]


def rotation_matrix_from_quaternion(quaternion, xp=np):
    """Body-to-world rotation matrices (..., 3, 3) from quaternions (..., 4) [w, x, y, z].

    The quaternion is normalised first, so MuJoCo's slightly drifted quaternions are fine. The
    platform's controller owns the formula; the task reads it from there.
    """
    return quat_to_rotation(quaternion, xp)


def yaw_quaternion(yaw_rad, xp=np):
    """Quaternions (..., 4) [w, x, y, z] of a pure rotation by yaw_rad (...,) about world z."""
    half = 0.5 * xp.asarray(yaw_rad)
    zero = xp.zeros_like(half)
    return xp.stack([xp.cos(half), zero, zero, xp.sin(half)], axis=-1)


def _block_ray_indices() -> np.ndarray:
    """Row-major ray index of each block's rays, (16, 9): block-major, rows then columns."""
    n, b = POOLED_GRID_SIZE, DEPTH_POOL_SIZE
    # ray index = (block_row * 3 + row_in_block) * 12 + block_col * 3 + col_in_block
    grid = np.arange(NUM_RAYS).reshape(n, b, n, b)  # block_row, row_in_block, block_col, col
    return grid.transpose(0, 2, 1, 3).reshape(n * n, b * b)


BLOCK_RAYS = _block_ray_indices()  # (16, 9)


def pool_depths(depths_m, ray_directions_body, max_range_m: float, xp=np):
    """Min-pool the 144 ray distances into 16 blocks of 3 x 3 rays.

    depths_m: (..., 144) hit distances (m), negative for a miss (MuJoCo's -1).
    ray_directions_body: (144, 3) unit ray directions in the body frame, row-major grid.
    Returns (pooled (..., 16) m in [0, max_range_m], directions (..., 16, 3) body frame of the
    ray that gave each block's minimum, the first such ray of the block on a tie).
    """
    depths_m = xp.asarray(depths_m)
    ranged = xp.where(depths_m < 0, max_range_m, xp.clip(depths_m, 0.0, max_range_m))
    blocks = ranged[..., BLOCK_RAYS]  # (..., 16, 9)
    nearest = xp.argmin(blocks, axis=-1)  # (..., 16) position inside the block
    pooled = xp.min(blocks, axis=-1)
    ray = xp.asarray(BLOCK_RAYS)[xp.arange(BLOCK_RAYS.shape[0]), nearest]  # (..., 16)
    directions = xp.asarray(ray_directions_body)[ray]  # (..., 16, 3)
    return pooled, directions


def build_observation(
    variant,
    position_m,
    rotation,
    velocity_mps,
    next_waypoint_m,
    visible_point_m,
    pooled_depths_m,
    xp=np,
):
    """Concatenate the observation of `variant` (layouts in the module docstring).

    position_m, velocity_mps, next_waypoint_m, visible_point_m: (..., 3) world frame;
    rotation: (..., 3, 3) body to world; pooled_depths_m: (..., 16) (ignored without depth).
    Returns (..., observation_size(variant)).
    """
    variant = ObservationVariant(variant)
    lead = rotation.shape[:-2]
    common = [
        velocity_mps,
        rotation.reshape(lead + (9,)),
        next_waypoint_m - position_m,
        visible_point_m - position_m,
    ]
    if variant == ObservationVariant.DEPTH:
        parts = common + [pooled_depths_m]
    elif variant == ObservationVariant.NO_DEPTH:
        parts = common
    else:
        parts = [position_m] + common
    return xp.concatenate(parts, axis=-1)
