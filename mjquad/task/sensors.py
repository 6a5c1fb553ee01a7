"""What the drone's sensors report, as array functions for NumPy and jax.numpy.

depth_image: the 144 ray distances as the onboard 12 x 12 depth image.

Sensor models (TaskConfig's "sensor and dynamics randomization" fields; all off by default): a
backend builds the true observation with mjquad.task.step, then `sense` replaces the parts a real
drone would measure imperfectly. Reward and termination keep reading the true state and depth.

  depth     each ray's hit distance d becomes clip(d * (1 + depth_noise_std_fraction * n), 0,
            max range), n ~ N(0, 1) (a ray that hits nothing keeps reading the range); with
            probability depth_dropout_probability the ray reads the max range instead; then the
            min-pooling of the observation. With depth_rate_hz the pooled image is only
            renewed every depth_update_every_steps control steps (and at every episode start)
            and held in between.
  velocity  + velocity_noise_std_mps * n per axis (world frame, m/s).
  attitude  R -> R @ exp([attitude_noise_std_rad * n]x): a small random rotation about the
            body axes (Rodrigues' formula), so the observed matrix stays a rotation.

The heading-frame observations (depth_heading, depth_heading_fine) are the ones built from the
noisy velocity and attitude: the heading frame is that of the noisy attitude, so its yaw error
turns the velocity, waypoint and visible-point vectors as well, and the rotation block keeps a
zero yaw residual. The velocity noise, isotropic, is the same in any frame.

The random numbers come in as `SensorDraws` from the backend (a NumPy Generator per env on the
CPU, jax.random on MJX), so both run the same arithmetic on the same numbers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjquad.task.config import ObservationVariant, TaskConfig
from mjquad.task.observation import (
    DEPTH_GRID_SIZE,
    NUM_RAYS,
    heading_cos_sin,
    observation_block_rays,
    pool_depths,
    to_heading_frame,
)

# First index of the velocity (3) and of the row-major rotation matrix (9) in each observation
# variant (mjquad.task.observation), and of the depths where there are any.
# Heading variants also name the first index of their two guidance vectors (next waypoint and
# visible point), which turn with the heading of the noisy attitude.
STATE_LAYOUT = {
    ObservationVariant.DEPTH: {"velocity": 0, "rotation": 3, "depth": 18},
    ObservationVariant.NO_DEPTH: {"velocity": 0, "rotation": 3, "depth": None},
    ObservationVariant.PRIVILEGED: {"velocity": 3, "rotation": 6, "depth": None},
    ObservationVariant.DEPTH_HEADING: {"velocity": 0, "rotation": 3, "depth": 18,
                                       "heading_guidance": 12},
    ObservationVariant.DEPTH_HEADING_FINE: {"velocity": 0, "rotation": 3, "depth": 18,
                                            "heading_guidance": 12},
}


class SensorDraws(NamedTuple):
    """The random numbers of one sensor reading, per environment."""

    depth_normal: object  # (N, 144) standard normal, one per ray
    depth_uniform: object  # (N, 144) uniform in [0, 1), one per ray (dropouts)
    velocity_normal: object  # (N, 3) standard normal
    attitude_normal: object  # (N, 3) standard normal


def draw_sensor_noise(rng: np.random.Generator, num_envs: int = 1) -> SensorDraws:
    """SensorDraws for `num_envs` environments from one NumPy Generator (the CPU backend)."""
    return SensorDraws(rng.standard_normal((num_envs, NUM_RAYS)),
                       rng.random((num_envs, NUM_RAYS)),
                       rng.standard_normal((num_envs, 3)), rng.standard_normal((num_envs, 3)))


def depth_image(depths_m, max_range_m: float, xp=np):
    """The depth grid (..., 144) as an image (..., 12, 12) float32, m in [0, max_range_m].

    Row 0 is the top of the image and column 0 its left (the body's +y side), as the rays are
    ordered (mjquad.quad.depth); a ray that hits nothing within range (-1) reads max_range_m,
    as the observation's pooling takes it.
    """
    depths_m = xp.asarray(depths_m)
    ranged = xp.where(depths_m < 0, max_range_m, xp.clip(depths_m, 0.0, max_range_m))
    shape = ranged.shape[:-1] + (DEPTH_GRID_SIZE, DEPTH_GRID_SIZE)
    return ranged.reshape(shape).astype(xp.float32)


def noisy_depths(depths_m, draws: SensorDraws, std_fraction: float, dropout_probability: float,
                 max_range_m: float, xp=np):
    """Ray distances (N, 144) as the depth sensor reads them (module docstring), m in
    [0, max_range_m]; misses (< 0, or beyond the range) read max_range_m, without noise."""
    depths_m = xp.asarray(depths_m)
    miss = (depths_m < 0) | (depths_m >= max_range_m)
    noisy = xp.clip(depths_m * (1.0 + std_fraction * draws.depth_normal), 0.0, max_range_m)
    return xp.where(miss | (draws.depth_uniform < dropout_probability), max_range_m, noisy)


def rotation_from_axis_angle(rotation_vector, xp=np):
    """Rotation matrices (..., 3, 3) of rotation vectors (..., 3) (axis * angle, rad)."""
    angle = xp.sqrt(xp.sum(rotation_vector * rotation_vector, axis=-1))[..., None, None]
    x, y, z = rotation_vector[..., 0], rotation_vector[..., 1], rotation_vector[..., 2]
    zero = xp.zeros_like(x)
    skew = xp.stack([xp.stack([zero, -z, y], -1), xp.stack([z, zero, -x], -1),
                     xp.stack([-y, x, zero], -1)], -2)  # (..., 3, 3)
    # sin(a)/a and (1 - cos(a))/a^2 by their series below 1e-4 rad, where the ratios lose digits.
    small = angle < 1e-4
    safe = xp.where(small, 1.0, angle)
    sin_ratio = xp.where(small, 1.0 - angle ** 2 / 6.0, xp.sin(safe) / safe)
    cos_ratio = xp.where(small, 0.5 - angle ** 2 / 24.0, (1.0 - xp.cos(safe)) / safe ** 2)
    return xp.eye(3) + sin_ratio * skew + cos_ratio * (skew @ skew)


def _turn_to_the_noisy_heading(parts: dict, layout: dict, observation, xp) -> None:
    """Turn a heading-frame observation's noisy velocity and rotation block (in parts) and its
    guidance vectors (from observation) into the heading frame of the noisy attitude: its
    heading in the true one is the yaw error, by which every vector turns back."""
    velocity, rotation = layout["velocity"], layout["rotation"]
    noisy = parts[rotation].reshape(-1, 3, 3)  # R_psi^T R P
    cos, sin = heading_cos_sin(noisy, xp)
    parts[velocity] = to_heading_frame(parts[velocity], cos, sin, xp)
    parts[rotation] = xp.swapaxes(to_heading_frame(xp.swapaxes(noisy, -1, -2), cos[:, None],
                                                   sin[:, None], xp), -1, -2).reshape(-1, 9)
    start = layout["heading_guidance"]
    guidance = observation[:, start:start + 6].reshape(-1, 2, 3)
    parts[start] = to_heading_frame(guidance, cos[:, None], sin[:, None], xp).reshape(-1, 6)


def sense(config: TaskConfig, observation, depths_m, held_depths_m, step_count,
          draws: SensorDraws, ray_directions_body, xp=np):
    """The observation (N, obs size) with the sensor models of `config` applied.

    depths_m: (N, 144) true ray distances (m, -1: miss) the observation was built from;
    held_depths_m: (N, B) the pooled depth image last observed (ignored where a new one is due);
    step_count: (N,) int control steps taken in the episode (0 at its start: always a new image).
    Returns (observation, pooled depths (N, B) observed now, to hold for the next steps); B is
    the number of the variant's depth blocks (observation_block_rays).
    """
    layout = STATE_LAYOUT.get(config.observation)
    if layout is None:
        raise ValueError(f"task config: the sensor models know no layout of the observation "
                         f"'{config.observation.value}' (known: "
                         f"{[variant.value for variant in STATE_LAYOUT]})")
    parts = {}
    start = layout["velocity"]
    parts[start] = (observation[:, start:start + 3]
                    + config.velocity_noise_std_mps * draws.velocity_normal)
    start = layout["rotation"]
    rotation = observation[:, start:start + 9].reshape(-1, 3, 3)
    perturbation = rotation_from_axis_angle(config.attitude_noise_std_rad * draws.attitude_normal,
                                            xp)
    parts[start] = (rotation @ perturbation).reshape(-1, 9)
    if "heading_guidance" in layout:
        _turn_to_the_noisy_heading(parts, layout, observation, xp)
    block_rays = observation_block_rays(config.observation)
    pooled = xp.zeros((observation.shape[0], block_rays.shape[0]), dtype=observation.dtype)
    if layout["depth"] is not None:
        sensed = noisy_depths(depths_m, draws, config.depth_noise_std_fraction,
                              config.depth_dropout_probability, config.depth_max_range_m, xp)
        fresh, _ = pool_depths(sensed, ray_directions_body, config.depth_max_range_m, xp,
                               block_rays)
        due = (xp.asarray(step_count) % config.depth_update_every_steps) == 0  # (N,)
        pooled = xp.where(due[:, None], fresh, held_depths_m)
        parts[layout["depth"]] = pooled
    pieces, position = [], 0
    for start in sorted(parts):
        pieces += [observation[:, position:start], parts[start].astype(observation.dtype)]
        position = start + parts[start].shape[-1]
    pieces.append(observation[:, position:])
    return xp.concatenate(pieces, axis=-1), pooled
