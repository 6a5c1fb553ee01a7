"""CTBR controller and rotor model as array functions: the twin of the C plugin (ctbr_plugin.c).

Every function takes the array module `xp` (numpy or jax.numpy), accepts leading batch dimensions
and uses no data-dependent Python control flow, so it runs under jit and vmap. The MJX backend
calls `ctbr_substep` once per physics substep and holds its wrench constant over the RK4 step,
exactly as the plugin does inside mj_step; the sequence is documented in ctbr_plugin.c.

Rotor order (thesis eq. 3.9): 1 front-left, 2 front-right, 3 rear-right, 4 rear-left.
"""

import numpy as np

from mjquad.quad.params import Platform

# Sign of rotor i's thrust in the roll, pitch and yaw torques of eq. (3.9), (4,) each.
ROLL_SIGN = np.array([1.0, -1.0, -1.0, 1.0])
PITCH_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])
YAW_SIGN = np.array([1.0, -1.0, 1.0, -1.0])


def normalized_to_ctbr(action, platform: Platform, xp=np):
    """Map a policy action a in [-1, 1]^4 (..., 4) to the CTBR command (..., 4):
    f_T = (a0 + 1) / 2 * 4 f_max (N), omega = a[1:] * body-rate limits (rad/s).
    Out-of-range actions are clipped first."""
    action = xp.clip(action, -1.0, 1.0)
    thrust_n = (action[..., 0:1] + 1.0) * 0.5 * platform.collective_thrust_max_n
    rates_rad_s = action[..., 1:4] * xp.asarray(platform.body_rate_max_rad_s)
    return xp.concatenate([thrust_n, rates_rad_s], axis=-1)


def clip_command(command, platform: Platform, xp=np):
    """Clip a CTBR command (..., 4) [f_T N, omega rad/s] to the platform limits."""
    thrust_n = xp.clip(command[..., 0:1], platform.collective_thrust_min_n,
                       platform.collective_thrust_max_n)
    rate_max = xp.asarray(platform.body_rate_max_rad_s)
    rates_rad_s = xp.clip(command[..., 1:4], -rate_max, rate_max)
    return xp.concatenate([thrust_n, rates_rad_s], axis=-1)


def rate_loop_torque(rate_cmd_rad_s, omega_rad_s, platform: Platform, xp=np):
    """Body-rate P loop with gyroscopic feed-forward, tau = J Kp (w_des - w) + w x J w (..., 3), N m."""
    inertia = xp.asarray(platform.inertia_kgm2)
    gain = xp.asarray(platform.rate_gain_p_1_s)
    return inertia * gain * (rate_cmd_rad_s - omega_rad_s) + xp.cross(omega_rad_s, inertia * omega_rad_s)


def allocate(thrust_n, torque_nm, platform: Platform, xp=np):
    """Rotor thrusts (..., 4) in [f_min, f_max] for collective thrust (...,) and torques (..., 3).

    Roll/pitch keep priority: the yaw torque is reduced first, then the collective thrust is
    shifted, and roll/pitch torques are scaled only if they alone exceed the thrust range.
    """
    f_min, f_max = platform.thrust_min_n, platform.thrust_max_n
    thrust_range = f_max - f_min
    lever = platform.rotor_lever_m
    roll_pitch = (xp.asarray(ROLL_SIGN) * torque_nm[..., 0:1]
                  + xp.asarray(PITCH_SIGN) * torque_nm[..., 1:2]) / (4.0 * lever)  # (..., 4)
    yaw = xp.asarray(YAW_SIGN) * torque_nm[..., 2:3] / (4.0 * platform.yaw_torque_coeff_m)  # (..., 4)

    rp_spread = xp.max(roll_pitch, axis=-1, keepdims=True) - xp.min(roll_pitch, axis=-1, keepdims=True)
    roll_pitch = roll_pitch * (thrust_range / xp.maximum(rp_spread, thrust_range))
    rp_min = xp.min(roll_pitch, axis=-1, keepdims=True)
    rp_max = xp.max(roll_pitch, axis=-1, keepdims=True)
    base = xp.clip(thrust_n[..., None] / 4.0, f_min - rp_min, f_max - rp_max)  # (..., 1)

    # largest share of the yaw torque that fits into each rotor's remaining room
    positive, negative = yaw > 0, yaw < 0
    room_up = f_max - base - roll_pitch
    room_down = f_min - base - roll_pitch
    limit = xp.where(positive, room_up / xp.where(positive, yaw, 1.0),
                     xp.where(negative, room_down / xp.where(negative, yaw, -1.0), xp.inf))
    yaw_scale = xp.clip(xp.min(limit, axis=-1, keepdims=True), 0.0, 1.0)
    return xp.clip(base + roll_pitch + yaw_scale * yaw, f_min, f_max)


def rotor_speed_command(rotor_thrust_n, platform: Platform, xp=np):
    """Commanded rotor speeds Omega_c = sqrt(f / c_f) (..., 4), rad/s."""
    return xp.sqrt(rotor_thrust_n / platform.thrust_coeff_n_s2)


def motor_lag(rotor_speed_rad_s, speed_cmd_rad_s, dt_s: float, platform: Platform, xp=np):
    """Exact solution of eq. (3.5) over dt_s with a constant command (..., 4), rad/s."""
    decay = float(np.exp(-dt_s / platform.motor_time_constant_s))
    return speed_cmd_rad_s + (rotor_speed_rad_s - speed_cmd_rad_s) * decay


def rotor_thrust(rotor_speed_rad_s, platform: Platform, xp=np):
    """Rotor thrusts f_i = clamp(c_f Omega_i^2, f_min, f_max) of eq. (3.7) (..., 4), N."""
    return xp.clip(platform.thrust_coeff_n_s2 * rotor_speed_rad_s**2,
                   platform.thrust_min_n, platform.thrust_max_n)


def mix_wrench(rotor_thrust_n, platform: Platform, xp=np):
    """Collective thrust and body torques [f_T N, tau_x, tau_y, tau_z N m] (..., 4), eqs. (3.6), (3.9)."""
    lever = platform.rotor_lever_m
    thrust = xp.sum(rotor_thrust_n, axis=-1, keepdims=True)
    tau_x = lever * xp.sum(xp.asarray(ROLL_SIGN) * rotor_thrust_n, axis=-1, keepdims=True)
    tau_y = lever * xp.sum(xp.asarray(PITCH_SIGN) * rotor_thrust_n, axis=-1, keepdims=True)
    tau_z = platform.yaw_torque_coeff_m * xp.sum(xp.asarray(YAW_SIGN) * rotor_thrust_n, axis=-1,
                                                 keepdims=True)
    return xp.concatenate([thrust, tau_x, tau_y, tau_z], axis=-1)


def quat_to_rotation(quat, xp=np):
    """Rotation matrix (..., 3, 3) body -> world of a quaternion (w, x, y, z) (..., 4); normalizes."""
    quat = quat / xp.linalg.norm(quat, axis=-1, keepdims=True)
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ]
    return xp.stack([xp.stack(row, axis=-1) for row in rows], axis=-2)


def drag_force_world(quat, velocity_world_m_s, drag_coeff_n_s_per_m, xp=np):
    """Linear body-frame drag of eq. (3.8) expressed in the world frame, -R diag(c_D) R^T v (..., 3), N."""
    rotation = quat_to_rotation(quat, xp)  # (..., 3, 3)
    velocity_body = xp.einsum("...ji,...j->...i", rotation, velocity_world_m_s)
    return xp.einsum("...ij,...j->...i", rotation, -drag_coeff_n_s_per_m * velocity_body)


def ctbr_substep(command, omega_rad_s, rotor_speed_rad_s, platform: Platform, dt_s: float, xp=np,
                 dynamics=None):
    """One physics substep of controller and rotors, from the state at the substep start.

    command (..., 4): CTBR [f_T N, omega rad/s] (clipped here); omega_rad_s (..., 3): body rates;
    rotor_speed_rad_s (..., 4). Returns (wrench (..., 4) [f_T N, tau N m] to hold constant during
    the step, rotor speeds (..., 4) at the substep end).
    dynamics (..., 7): the episode's true dynamics [s_m, s_J, s_f, s_k, wind (3)]
    (mjquad.task.dynamics_randomization); None: the nominal platform. The controller keeps the
    nominal parameters; the rotors have c_f s_f and k_mot s_k, and the wrench is scaled to make
    the model's nominal body fly as one of mass m s_m and inertia J s_J (as ctbr_plugin.c does).
    """
    command = clip_command(command, platform, xp)
    torque = rate_loop_torque(command[..., 1:4], omega_rad_s, platform, xp)
    thrust_cmd = allocate(command[..., 0], torque, platform, xp)
    speed_cmd = rotor_speed_command(thrust_cmd, platform, xp)
    if dynamics is None:
        rotor_speed_next = motor_lag(rotor_speed_rad_s, speed_cmd, dt_s, platform, xp)
        wrench = mix_wrench(rotor_thrust(rotor_speed_next, platform, xp), platform, xp)
        return wrench, rotor_speed_next
    decay = xp.exp(-dt_s / (platform.motor_time_constant_s * dynamics[..., 3:4]))
    rotor_speed_next = speed_cmd + (rotor_speed_rad_s - speed_cmd) * decay
    thrust = rotor_thrust(rotor_speed_next, platform, xp) * dynamics[..., 2:3]
    wrench = mix_wrench(thrust, platform, xp) / xp.concatenate(
        [dynamics[..., 0:1], dynamics[..., 1:2], dynamics[..., 1:2], dynamics[..., 1:2]], axis=-1)
    return wrench, rotor_speed_next


def plant_force_world(drag_force_n, dynamics, xp=np):
    """Drag (..., 3) plus the wind of `dynamics` (..., 7), divided by its mass scale: the world
    force (N) that makes the nominal body fly as one of mass m s_m (as ctbr_plugin.c does)."""
    return (drag_force_n + dynamics[..., 4:7]) / dynamics[..., 0:1]
