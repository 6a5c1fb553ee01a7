"""The policy's observation (thesis §4.1.5), written once for NumPy and jax.numpy.

Layouts by variant (all vectors in the world frame, as in the thesis; positions relative to the
drone point from the drone to the target, m; velocity m/s):

  depth (34):      [0:3] velocity | [3:12] rotation matrix | [12:15] next waypoint - position |
                   [15:18] furthest visible guiding-path point - position | [18:34] 16 depths (m)
  no_depth (18):   the first 18 values of `depth`
  privileged (21): [0:3] absolute position (m) | [3:21] the first 18 values of `depth`
                   (the minimum-time RL baseline: full position, no depth, no yaw constraint)
  depth_heading (34): the layout of `depth` in the heading frame (below), not the world frame
  depth_heading_fine (54): `depth_heading` with a finer depth image: [18:54] 36 depths (m), the
                   6 x 6 blocks of 2 x 2 rays (our deviation: the 4 x 4 image of 3 x 3 rays
                   blurs a 22.5 deg sector of a thin trunk into one value)

Heading frame (`depth_heading`, our deviation from the thesis): the world frame turned about
world z by the drone's heading psi, the direction of the horizontal part of body x. The
velocity, next-waypoint and visible-point vectors are R_psi^T v, and the rotation block holds
R_psi^T R: roll and pitch only, its [1, 0] entry (the yaw residual) zero. Turning the whole world
(drone, waypoints, obstacles) about z then leaves the observation unchanged, so a policy cannot
learn one direction of travel. Degenerate case: where body x is vertical (|horizontal part| <
HEADING_EPSILON) the heading is that of -sign(body x_z) * body z's horizontal part, the yaw that
ZYX angles give at pitch +-90 deg with zero roll; no choice is continuous there (a heading that
turns with the world cannot be continuous on all of SO(3)), and a flying drone never gets there.

The rotation matrix R maps body-frame vectors to the world frame and is stored row-major
(R[0,0], R[0,1], R[0,2], R[1,0], ...), so its columns are the body axes in the world frame.
The world frame is kept (rather than the body frame) to match the thesis; R carries the attitude.

Depth: the 12 x 12 body-frame ray grid (row-major) is split into 4 x 4 blocks of 3 x 3 rays
(6 x 6 blocks of 2 x 2 rays for depth_heading_fine); each block gives its smallest distance,
clipped to the maximum range (a ray that hits nothing, distance < 0 from MuJoCo, reads the
maximum range). The values are ordered row-major over the blocks. The obstacle-avoidance reward
r_OA (eq. 4.11) takes the same blocks as the observation.
"""

from __future__ import annotations

import numpy as np

from mjquad.quad.controller import quat_to_rotation
from mjquad.task.config import ObservationVariant

DEPTH_GRID_SIZE = 12  # rays per side of the depth grid
DEPTH_POOL_SIZE = 3  # rays per side of one pooled block (the thesis's)
POOLED_GRID_SIZE = DEPTH_GRID_SIZE // DEPTH_POOL_SIZE  # 4
NUM_RAYS = DEPTH_GRID_SIZE * DEPTH_GRID_SIZE  # 144
NUM_POOLED = POOLED_GRID_SIZE * POOLED_GRID_SIZE  # 16
FINE_POOL_SIZE = 2  # rays per side of one block of depth_heading_fine: 6 x 6 blocks

# Body x counts as vertical below this horizontal length (far above float32 rounding of R).
HEADING_EPSILON = 1e-4

OBSERVATION_SIZES = {
    ObservationVariant.DEPTH: 18 + NUM_POOLED,
    ObservationVariant.DEPTH_HEADING: 18 + NUM_POOLED,
    ObservationVariant.DEPTH_HEADING_FINE: 18 + (DEPTH_GRID_SIZE // FINE_POOL_SIZE) ** 2,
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


def heading_cos_sin(rotation, xp=np):
    """cos and sin (...,) of the heading psi of body-to-world rotations (..., 3, 3): the
    direction of body x's horizontal part, or where body x is vertical that of
    -sign(body x_z) * body z's horizontal part (module docstring)."""
    body_x, body_z = rotation[..., :, 0], rotation[..., :, 2]  # (..., 3) world
    vertical = xp.hypot(body_x[..., 0], body_x[..., 1]) < HEADING_EPSILON  # (...,)
    flip = -xp.where(body_x[..., 2] >= 0, 1.0, -1.0)[..., None]
    horizontal = xp.where(vertical[..., None], flip * body_z[..., :2], body_x[..., :2])
    length = xp.hypot(horizontal[..., 0], horizontal[..., 1])
    safe = length > 0  # false only for a matrix that is no rotation: heading 0
    divisor = xp.where(safe, length, 1.0)
    return (xp.where(safe, horizontal[..., 0] / divisor, 1.0),
            xp.where(safe, horizontal[..., 1] / divisor, 0.0))


def to_heading_frame(vectors, cos, sin, xp=np):
    """World vectors (..., 3) as R_psi^T v, with cos, sin (...,) of the heading psi."""
    x, y = vectors[..., 0], vectors[..., 1]
    return xp.stack([cos * x + sin * y, -sin * x + cos * y, vectors[..., 2]], axis=-1)


def block_ray_indices(pool_size: int = DEPTH_POOL_SIZE) -> np.ndarray:
    """Row-major ray index of each block's rays, (B, pool_size^2) with B = (12 / pool_size)^2:
    block-major, rows then columns."""
    if pool_size < 1 or DEPTH_GRID_SIZE % pool_size:
        raise ValueError(f"depth pooling: a block of {pool_size} rays a side does not divide "
                         f"the {DEPTH_GRID_SIZE} x {DEPTH_GRID_SIZE} ray grid")
    n, b = DEPTH_GRID_SIZE // pool_size, pool_size
    # ray index = (block_row * b + row_in_block) * 12 + block_col * b + col_in_block
    grid = np.arange(NUM_RAYS).reshape(n, b, n, b)  # block_row, row_in_block, block_col, col
    return grid.transpose(0, 2, 1, 3).reshape(n * n, b * b)


BLOCK_RAYS = block_ray_indices()  # (16, 9)
_FINE_BLOCK_RAYS = block_ray_indices(FINE_POOL_SIZE)  # (36, 4)


def observation_block_rays(variant) -> np.ndarray:
    """The pooling blocks (B, K) of `variant`'s depth image: the thesis's 16 blocks of 3 x 3
    rays, or depth_heading_fine's 36 of 2 x 2. Variants without depth get the thesis's (their
    pooling is unused: they cast no rays and r_OA is off)."""
    if ObservationVariant(variant) == ObservationVariant.DEPTH_HEADING_FINE:
        return _FINE_BLOCK_RAYS
    return BLOCK_RAYS


def pool_depths(depths_m, ray_directions_body, max_range_m: float, xp=np, block_rays=BLOCK_RAYS):
    """Min-pool the 144 ray distances into the blocks block_rays (B, K) of ray indices, by
    default the thesis's 16 blocks of 3 x 3 rays.

    depths_m: (..., 144) hit distances (m), negative for a miss (MuJoCo's -1).
    ray_directions_body: (144, 3) unit ray directions in the body frame, row-major grid.
    Returns (pooled (..., B) m in [0, max_range_m], directions (..., B, 3) body frame of the
    ray that gave each block's minimum, the first such ray of the block on a tie).
    """
    depths_m = xp.asarray(depths_m)
    ranged = xp.where(depths_m < 0, max_range_m, xp.clip(depths_m, 0.0, max_range_m))
    blocks = ranged[..., block_rays]  # (..., B, K)
    nearest = xp.argmin(blocks, axis=-1)  # (..., B) position inside the block
    pooled = xp.min(blocks, axis=-1)
    ray = xp.asarray(block_rays)[xp.arange(block_rays.shape[0]), nearest]  # (..., B)
    directions = xp.asarray(ray_directions_body)[ray]  # (..., B, 3)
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
    rotation: (..., 3, 3) body to world; pooled_depths_m: (..., B) the variant's blocks
    (observation_block_rays; ignored without depth).
    The heading variants turn the vectors and R into the heading frame first.
    Returns (..., observation_size(variant)).
    """
    variant = ObservationVariant(variant)
    lead = rotation.shape[:-2]
    if variant in (ObservationVariant.DEPTH_HEADING, ObservationVariant.DEPTH_HEADING_FINE):
        cos, sin = heading_cos_sin(rotation, xp)
        # Every world vector, and each column of R, turned by R_psi^T.
        velocity_mps, next_waypoint_m, visible_point_m, position_m = (
            to_heading_frame(v, cos, sin, xp) for v in
            (velocity_mps, next_waypoint_m, visible_point_m, position_m))
        rotation = xp.swapaxes(to_heading_frame(xp.swapaxes(rotation, -1, -2), cos[..., None],
                                                sin[..., None], xp), -1, -2)
    common = [
        velocity_mps,
        rotation.reshape(lead + (9,)),
        next_waypoint_m - position_m,
        visible_point_m - position_m,
    ]
    if variant in (ObservationVariant.DEPTH, ObservationVariant.DEPTH_HEADING,
                   ObservationVariant.DEPTH_HEADING_FINE):
        parts = common + [pooled_depths_m]
    elif variant == ObservationVariant.NO_DEPTH:
        parts = common
    else:
        parts = [position_m] + common
    return xp.concatenate(parts, axis=-1)
