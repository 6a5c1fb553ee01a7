"""Control latency (TaskConfig.control_latency_max_steps; off by default), for NumPy and jax.numpy.

Each episode draws a latency L uniformly from {0, ..., control_latency_max_steps} control steps;
the command the physics receives at step t is the policy's action of step t - L. The backend
keeps, per environment, the last max + 1 actions (newest first); at an episode start they all
hold the hover action (collective thrust = the weight, no body rates), the command a hovering
drone was flying before the policy's first action arrives.
"""

from __future__ import annotations

import numpy as np


def hover_action(platform, xp=np):
    """Normalized action (4,) of hover thrust and zero body rates (mjquad.quad.controller)."""
    thrust = 2.0 * platform.hover_thrust_n / platform.collective_thrust_max_n - 1.0
    return xp.asarray([thrust, 0.0, 0.0, 0.0])


def initial_action_buffer(platform, max_steps: int, num_envs: int, xp=np):
    """(N, max_steps + 1, 4) hover actions: the buffer of a new episode."""
    return xp.broadcast_to(hover_action(platform, xp), (num_envs, max_steps + 1, 4)) + 0.0


def delayed_actions(buffer, actions, latency_steps, xp=np):
    """Push actions (N, 4) into buffer (N, max + 1, 4) (newest first) and pick, per env, the
    action latency_steps (N,) int steps old. Returns (applied actions (N, 4), new buffer)."""
    buffer = xp.concatenate([actions[:, None, :], buffer[:, :-1, :]], axis=1)
    applied = xp.take_along_axis(buffer, latency_steps[:, None, None], axis=1)[:, 0, :]
    return applied, buffer
