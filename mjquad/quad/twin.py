"""Physics substeps of a plugin-free model (build_model(backend="mjx")) driven by the array twin of
the CTBR plugin: the controller output becomes the motor ctrl (wrench) and drag the body's
xfrc_applied, both held for one RK4 step.

`make_mjx_substep` is the MJX backend's substep; `cpu_twin_substep` does the same with NumPy and
mujoco.mj_step, which lets tests compare the twin math with the plugin without JAX.
Rotor speeds (..., 4) rad/s and drag coefficients (..., 3) N s/m are carried by the caller.
"""

import mujoco
import numpy as np

from mjquad.quad.controller import ctbr_substep, drag_force_world, plant_force_world
from mjquad.quad.model import quad_index
from mjquad.quad.params import Platform


def cpu_twin_substep(model: mujoco.MjModel, data: mujoco.MjData, command, rotor_speed_rad_s,
                     drag_coeff_n_s_per_m, platform: Platform, dynamics=None):
    """Advance `data` one physics substep in place; return the new rotor speeds (4,).
    dynamics (7,): true dynamics (mjquad.task.dynamics_randomization); None: nominal."""
    index = quad_index(model)
    qpos, qvel = data.qpos[index.qpos_slice], data.qvel[index.qvel_slice]
    wrench, rotor_speed = ctbr_substep(np.asarray(command, dtype=float), qvel[3:6],
                                       np.asarray(rotor_speed_rad_s, dtype=float), platform,
                                       model.opt.timestep, np, dynamics)
    data.ctrl[list(index.actuator_ids)] = wrench
    drag = drag_force_world(qpos[3:7], qvel[0:3], np.asarray(drag_coeff_n_s_per_m), np)
    if dynamics is not None:
        drag = plant_force_world(drag, np.asarray(dynamics), np)
    data.xfrc_applied[index.body_id, :3] = drag
    data.xfrc_applied[index.body_id, 3:] = 0.0
    mujoco.mj_step(model, data)
    return rotor_speed


def make_mjx_substep(model: mujoco.MjModel, platform: Platform):
    """A jittable function (mjx_model, mjx_data, command (4,), rotor_speed (4,), drag_coeff (3,),
    dynamics (7,) or None) -> (mjx_data, rotor_speed) for one physics substep of `model` (built
    with backend="mjx"); dynamics: true dynamics (mjquad.task.dynamics_randomization)."""
    import jax.numpy as jnp
    from mujoco import mjx

    index = quad_index(model)
    qpos_start, qvel_start = index.qpos_slice.start, index.qvel_slice.start
    actuator_ids = jnp.asarray(index.actuator_ids)
    dt_s = float(model.opt.timestep)

    def substep(mjx_model, mjx_data, command, rotor_speed_rad_s, drag_coeff_n_s_per_m,
                dynamics=None):
        quat = mjx_data.qpos[qpos_start + 3:qpos_start + 7]
        velocity = mjx_data.qvel[qvel_start:qvel_start + 3]
        omega = mjx_data.qvel[qvel_start + 3:qvel_start + 6]
        wrench, rotor_speed = ctbr_substep(command, omega, rotor_speed_rad_s, platform, dt_s, jnp,
                                           dynamics)
        drag = drag_force_world(quat, velocity, drag_coeff_n_s_per_m, jnp)
        if dynamics is not None:
            drag = plant_force_world(drag, dynamics, jnp)
        ctrl = mjx_data.ctrl.at[actuator_ids].set(wrench)
        xfrc = mjx_data.xfrc_applied.at[index.body_id].set(jnp.concatenate([drag, jnp.zeros(3)]))
        mjx_data = mjx.step(mjx_model, mjx_data.replace(ctrl=ctrl, xfrc_applied=xfrc))
        return mjx_data, rotor_speed

    return substep
