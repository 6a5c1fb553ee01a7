"""Geometric tracking controller on SE(3) (Lee, Leok & McClamroch, 2010) with CTBR output.

The position loop asks for the force F = m (a_ref + g e_z - K_p e_p - K_v e_v) + D v, with D v
the nominal linear drag (thesis eq. 3.8) seen in the world frame. The desired attitude R_d has
its body z along F and its heading at yaw_ref. The outputs are a collective thrust and body
rates, the command the platform's own rate loop takes (no torques here):

  thrust   f = F . (R e_z)                                   (N)
  rates    omega = R^T R_d omega_ff - K_R e_R,  e_R = 1/2 vee(R_d^T R - R^T R_d)   (rad/s)

where omega_ff are the body rates of the reference (from its jerk and yaw rate, Mellinger &
Kumar 2011). Written once for NumPy and jax.numpy over any leading batch dimensions.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mjquad.quad.params import Platform
from mjquad.task.observation import rotation_matrix_from_quaternion

MIN_VERTICAL_FORCE_FRACTION = 0.2  # the force always lifts by at least this share of m g


@dataclass(frozen=True)
class SE3Gains:
    """Feedback gains: position (1/s^2), velocity (1/s), attitude (1/s)."""

    position_1_s2: float = 9.0
    velocity_1_s: float = 5.0
    attitude_1_s: float = 9.0


class Reference(NamedTuple):
    """The trajectory to follow at the current time (world frame), each (..., 3) or (...,)."""

    position_m: object
    velocity_mps: object
    acceleration_mps2: object
    jerk_mps3: object
    yaw_rad: object  # (...,)
    yaw_rate_radps: object  # (...,)


def _vee(skew, xp):
    """(..., 3, 3) skew-symmetric -> (..., 3) vector."""
    return xp.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], axis=-1)


def _normalize(vector, xp):
    return vector / xp.maximum(xp.linalg.norm(vector, axis=-1, keepdims=True), 1e-9)


def _dot(a, b, xp):
    return xp.sum(a * b, axis=-1, keepdims=True)


def se3_ctbr(reference: Reference, position_m, quaternion, velocity_mps, platform: Platform,
             gains: SE3Gains = SE3Gains(), xp=np):
    """CTBR command (..., 4) [f_T N, omega_x, omega_y, omega_z rad/s], unclipped.

    position_m, velocity_mps: (..., 3) world; quaternion: (..., 4) [w, x, y, z] body to world.
    """
    mass = platform.mass_kg
    e_z = xp.asarray([0.0, 0.0, 1.0])
    rotation = rotation_matrix_from_quaternion(quaternion, xp)  # (..., 3, 3)
    error_p = position_m - reference.position_m
    error_v = velocity_mps - reference.velocity_mps
    # Nominal drag, -R diag(c) R^T v, is cancelled by the force command.
    drag_body = xp.asarray(platform.drag_coeff_n_s_per_m) * xp.einsum(
        "...ji,...j->...i", rotation, velocity_mps)
    drag_compensation = xp.einsum("...ij,...j->...i", rotation, drag_body)
    force = mass * (reference.acceleration_mps2 + platform.gravity_m_s2 * e_z
                    - gains.position_1_s2 * error_p - gains.velocity_1_s * error_v)
    force = force + drag_compensation
    # Never ask the drone to push downwards: that would flip the desired attitude.
    lift = xp.maximum(force[..., 2:3], MIN_VERTICAL_FORCE_FRACTION * mass * platform.gravity_m_s2)
    force = xp.concatenate([force[..., 0:2], lift], axis=-1)

    body_z = rotation[..., :, 2]
    thrust_n = _dot(force, body_z, xp)  # (..., 1)

    z_desired = _normalize(force, xp)
    yaw = reference.yaw_rad
    heading = xp.stack([xp.cos(yaw), xp.sin(yaw), xp.zeros_like(yaw)], axis=-1)
    y_desired = _normalize(xp.cross(z_desired, heading), xp)
    x_desired = xp.cross(y_desired, z_desired)
    rotation_desired = xp.stack([x_desired, y_desired, z_desired], axis=-1)  # columns

    # Reference body rates from the jerk: the change of the thrust direction, and the yaw rate.
    force_norm = xp.linalg.norm(force, axis=-1, keepdims=True)
    jerk = reference.jerk_mps3
    h_omega = mass / force_norm * (jerk - _dot(z_desired, jerk, xp) * z_desired)
    omega_ff = xp.concatenate([
        -_dot(h_omega, y_desired, xp),
        _dot(h_omega, x_desired, xp),
        reference.yaw_rate_radps[..., None] * z_desired[..., 2:3],
    ], axis=-1)  # (..., 3) in the desired body frame

    rt_rd = xp.einsum("...ji,...jk->...ik", rotation, rotation_desired)  # R^T R_d
    error_r = 0.5 * _vee(xp.swapaxes(rt_rd, -1, -2) - rt_rd, xp)
    rates = xp.einsum("...ij,...j->...i", rt_rd, omega_ff) - gains.attitude_1_s * error_r
    return xp.concatenate([thrust_n, rates], axis=-1)


def ctbr_to_normalized(command, platform: Platform, xp=np):
    """Inverse of mjquad.quad.controller.normalized_to_ctbr, clipped to [-1, 1]. (..., 4)."""
    thrust = 2.0 * command[..., 0:1] / platform.collective_thrust_max_n - 1.0
    rates = command[..., 1:4] / xp.asarray(platform.body_rate_max_rad_s)
    return xp.clip(xp.concatenate([thrust, rates], axis=-1), -1.0, 1.0)
