"""Scripted pilots with a known outcome, for tests and sanity checks."""

from __future__ import annotations

import numpy as np

from mjquad.quad.params import Platform


def hover_action(platform: Platform) -> np.ndarray:
    """The normalized action (4,) of hover thrust m g and zero body rates."""
    thrust = 2.0 * platform.hover_thrust_n / platform.collective_thrust_max_n - 1.0
    return np.array([thrust, 0.0, 0.0, 0.0])


class ConstantActionPilot:
    """Sends the same normalized action (4,) at every step; hover thrust and zero rates default.

    From a level start this holds the attitude and the height, so the drone coasts along its
    start velocity, slowed only by the linear drag.
    """

    name = "constant"

    def __init__(self, action=None, observation: str = "privileged"):
        self.action = None if action is None else np.asarray(action, dtype=np.float64)
        self.observation = observation

    def start(self, world, track, num_envs: int) -> None:
        if self.action is None:
            self.action = hover_action(world.platform)
        self.num_envs = num_envs

    def act(self, observation, physics, time_s: float) -> np.ndarray:
        return np.broadcast_to(self.action, (physics.position_m.shape[0], 4))
