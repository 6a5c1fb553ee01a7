"""Randomized true dynamics per episode (TaskConfig mass/inertia/thrust/motor/wind fields; off by
default), for NumPy and jax.numpy.

An episode's dynamics is a vector (..., DYNAMICS_SIZE) = [s_m, s_J, s_f, s_k, F_x, F_y, F_z]:
the drone's mass is m s_m, its inertia J s_J (one factor for all three axes), its rotors' thrust
coefficient c_f s_f, its motor time constant k_mot s_k, and a constant world-frame wind force F
(N, horizontal) pushes it. Each factor s is drawn uniformly in [1 - f, 1 + f] of its config
fraction f; the wind's magnitude uniformly in [0, wind_force_max_n], its heading uniformly.

The controller does not know: it keeps the platform's nominal parameters (models/platform.yaml).
Both backends carry the vector per environment (the CPU plugin in plugin_state, the MJX twin in
the state's info) and apply it in mjquad.quad.controller / ctbr_plugin.c.
"""

from __future__ import annotations

import math

import numpy as np

DYNAMICS_SIZE = 7
NOMINAL_DYNAMICS = (1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
# Uniform numbers one episode's draw takes: four factors, the wind's magnitude and its heading.
NUM_UNIFORMS = 6


def nominal_dynamics(num_envs: int, xp=np):
    """(N, DYNAMICS_SIZE) nominal dynamics: the platform as loaded, no wind."""
    return xp.broadcast_to(xp.asarray(NOMINAL_DYNAMICS), (num_envs, DYNAMICS_SIZE)) + 0.0


def draw_dynamics(config, uniforms, xp=np):
    """Dynamics (N, DYNAMICS_SIZE) of `config`'s ranges from uniforms (N, NUM_UNIFORMS) in [0, 1)."""
    fractions = xp.asarray([config.mass_randomization_fraction,
                            config.inertia_randomization_fraction,
                            config.thrust_coeff_randomization_fraction,
                            config.motor_time_constant_randomization_fraction])
    factors = 1.0 + fractions * (2.0 * uniforms[:, 0:4] - 1.0)  # (N, 4)
    magnitude_n = config.wind_force_max_n * uniforms[:, 4]
    heading_rad = 2.0 * math.pi * uniforms[:, 5]
    wind_n = xp.stack([magnitude_n * xp.cos(heading_rad), magnitude_n * xp.sin(heading_rad),
                       xp.zeros_like(magnitude_n)], axis=-1)  # (N, 3)
    return xp.concatenate([factors, wind_n], axis=-1)
