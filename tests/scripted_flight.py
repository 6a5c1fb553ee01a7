"""A scripted pilot for tests: fly along a world direction at a set speed from the observation."""

import numpy as np


def velocity_action(obs, direction, speed_mps: float, platform) -> np.ndarray:
    """The normalized CTBR action of a velocity loop towards speed_mps * direction (unit, world),
    heading along it, read from the depth observation's velocity (0:3) and rotation (3:12)."""
    velocity, rotation = obs[0:3], obs[3:12].reshape(3, 3)
    accel = 4.0 * (speed_mps * direction - velocity) + np.array([0.0, 0.0, platform.gravity_m_s2])
    thrust_n = platform.mass_kg * float(accel @ rotation[:, 2])
    rates = 8.0 * rotation.T @ np.cross(rotation[:, 2], accel / np.linalg.norm(accel))
    heading_error = np.arctan2(direction[1], direction[0]) - np.arctan2(rotation[1, 0],
                                                                        rotation[0, 0])
    rates[2] = 2.0 * np.angle(np.exp(1j * heading_error))
    action = np.concatenate([[2.0 * thrust_n / platform.collective_thrust_max_n - 1.0],
                             rates / np.asarray(platform.body_rate_max_rad_s)])
    return np.clip(action, -1.0, 1.0)
