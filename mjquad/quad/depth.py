"""Ray directions of the 12x12 depth camera and the thesis's 3x3 min-pooling to 4x4.

The camera rangefinder of models/quadrotor.xml casts one ray per pixel through the pixel centre,
row-major with row 0 at the top of the image and column 0 at its left (body +y side). The task
casts the same rays itself once per control step (mj_multiRay / mjx.ray) along
`ray_directions_body`, so the sensor may stay disabled during physics substeps.
"""

import math

import numpy as np

from mjquad.quad.model import DepthCameraConfig, camera_quat

POOL = 3  # 12x12 -> 4x4 by the minimum over each 3x3 block (thesis section 4.1.2)


def ray_directions_camera(camera: DepthCameraConfig = DepthCameraConfig()) -> np.ndarray:
    """Unit ray directions (144, 3) in the camera frame (looking along -z, image up +y)."""
    n = camera.resolution
    half_extent = math.tan(math.radians(camera.fovy_deg) / 2.0)  # square image: same both axes
    centres = (2.0 * (np.arange(n) + 0.5) / n - 1.0) * half_extent  # (n,) left->right / bottom->top
    x = np.tile(centres, n)  # column index varies fastest
    y = np.repeat(centres[::-1], n)  # row 0 is the top
    rays = np.stack([x, y, -np.ones(n * n)], axis=-1)
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


def camera_rotation_body(camera: DepthCameraConfig = DepthCameraConfig()) -> np.ndarray:
    """Rotation matrix (3, 3) camera -> body frame."""
    w, x, y, z = camera_quat(camera.pitch_deg)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def ray_directions_body(camera: DepthCameraConfig = DepthCameraConfig()) -> np.ndarray:
    """Unit ray directions (144, 3) in the body frame, in the rangefinder's order; the rays start
    at the body origin (the centre of mass)."""
    return ray_directions_camera(camera) @ camera_rotation_body(camera).T


def min_pool(depth, xp=np, resolution: int = 12):
    """Minimum over each 3x3 block of a row-major depth grid: (..., 144) -> (..., 16), row-major 4x4."""
    blocks = resolution // POOL
    grid = xp.reshape(depth, depth.shape[:-1] + (blocks, POOL, blocks, POOL))
    return xp.reshape(xp.min(grid, axis=(-3, -1)), depth.shape[:-1] + (blocks * blocks,))
