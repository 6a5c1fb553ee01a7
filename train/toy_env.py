"""PointReach-v0: a 2-D point mass steered to a goal, the trainers' smoke-test task.

The dynamics and reward are written once over the array module (`xp`); `PointReachJax` wraps them in
the functional (MJX-style) protocol and `PointReachGym` in a Gymnasium env, so both trainers are
tested on the same task. Episodes terminate on reaching the goal and are truncated at a time limit,
which exercises both ends of an episode.
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

ARENA_HALF_WIDTH_M = 1.0
MAX_SPEED_M_S = 1.0
CONTROL_DT_S = 0.1
GOAL_RADIUS_M = 0.1
MAX_EPISODE_STEPS = 40
REACH_BONUS = 1.0
OBS_SIZE = 4  # goal - position (2), position (2)
ACTION_SIZE = 2  # velocity command in [-1, 1] * MAX_SPEED_M_S


def observe(position_m, goal_m, xp):
    """Observation (..., 4): offset to the goal and position."""
    return xp.concatenate([goal_m - position_m, position_m], axis=-1)


def step_point(position_m, goal_m, action, xp):
    """Move by the clipped velocity command; reward progress toward the goal plus a reach bonus.

    position_m, goal_m: (..., 2); action: (..., 2). Returns (position_m, reward_terms, reached).
    """
    velocity_m_s = xp.clip(action, -1.0, 1.0) * MAX_SPEED_M_S
    new_position_m = xp.clip(position_m + velocity_m_s * CONTROL_DT_S, -ARENA_HALF_WIDTH_M, ARENA_HALF_WIDTH_M)
    distance_before_m = xp.linalg.norm(goal_m - position_m, axis=-1)
    distance_m = xp.linalg.norm(goal_m - new_position_m, axis=-1)
    reached = distance_m < GOAL_RADIUS_M
    terms = {
        "reward/progress": (distance_before_m - distance_m) / (MAX_SPEED_M_S * CONTROL_DT_S),
        "reward/reach": xp.where(reached, REACH_BONUS, 0.0),
    }
    return new_position_m, terms, reached


class PointReachState(NamedTuple):
    obs: jax.Array  # (4,)
    reward: jax.Array  # ()
    terminated: jax.Array  # () float
    truncated: jax.Array  # () float
    metrics: dict  # {"reward/progress", "reward/reach", "success", "speed"}: ()
    info: dict  # {"terminal_obs": (4,), "train_progress": (), "position_m": (2,), "goal_m": (2,), "step": (), "rng": key}


class PointReachJax:
    """Functional JAX version (reset(rng) -> State, step(State, action) -> State, auto-reset on done)."""

    observation_size = OBS_SIZE
    action_size = ACTION_SIZE

    def _start(self, rng):
        position_key, goal_key = jax.random.split(rng)
        position_m = jax.random.uniform(position_key, (2,), minval=-ARENA_HALF_WIDTH_M, maxval=ARENA_HALF_WIDTH_M)
        goal_m = jax.random.uniform(goal_key, (2,), minval=-ARENA_HALF_WIDTH_M, maxval=ARENA_HALF_WIDTH_M)
        return position_m, goal_m

    def reset(self, rng) -> PointReachState:
        rng, start_key = jax.random.split(rng)
        position_m, goal_m = self._start(start_key)
        obs = observe(position_m, goal_m, jnp)
        zero = jnp.zeros(())
        metrics = {"reward/progress": zero, "reward/reach": zero, "success": zero, "speed": zero}
        info = {
            "terminal_obs": obs,
            "train_progress": zero,
            "position_m": position_m,
            "goal_m": goal_m,
            "step": zero,
            "rng": rng,
        }
        return PointReachState(obs, zero, zero, zero, metrics, info)

    def step(self, state: PointReachState, action) -> PointReachState:
        info = state.info
        position_m, terms, reached = step_point(info["position_m"], info["goal_m"], action, jnp)
        step = info["step"] + 1.0
        terminated = reached.astype(jnp.float32)
        truncated = jnp.where(reached, 0.0, (step >= MAX_EPISODE_STEPS).astype(jnp.float32))
        done = jnp.maximum(terminated, truncated)
        terminal_obs = observe(position_m, info["goal_m"], jnp)
        rng, start_key = jax.random.split(info["rng"])
        reset_position_m, reset_goal_m = self._start(start_key)
        position_m = jnp.where(done > 0, reset_position_m, position_m)
        goal_m = jnp.where(done > 0, reset_goal_m, info["goal_m"])
        metrics = dict(terms)
        metrics["success"] = terminated
        metrics["speed"] = jnp.linalg.norm(jnp.clip(action, -1.0, 1.0)) * MAX_SPEED_M_S
        new_info = dict(info)
        new_info.update(
            terminal_obs=terminal_obs, position_m=position_m, goal_m=goal_m, step=step * (1.0 - done), rng=rng
        )
        reward = terms["reward/progress"] + terms["reward/reach"]
        return PointReachState(observe(position_m, goal_m, jnp), reward, terminated, truncated, metrics, new_info)


class PointReachGym(gymnasium.Env):
    """Gymnasium version with the same dynamics and reward (NumPy)."""

    metadata = {"render_modes": [], "render_fps": round(1.0 / CONTROL_DT_S)}

    def __init__(self):
        self.observation_space = gymnasium.spaces.Box(-2.0, 2.0, (OBS_SIZE,), np.float32)
        self.action_space = gymnasium.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), np.float32)
        self._position_m = np.zeros(2)
        self._goal_m = np.zeros(2)
        self._step = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._position_m = self.np_random.uniform(-ARENA_HALF_WIDTH_M, ARENA_HALF_WIDTH_M, 2)
        self._goal_m = self.np_random.uniform(-ARENA_HALF_WIDTH_M, ARENA_HALF_WIDTH_M, 2)
        self._step = 0
        return observe(self._position_m, self._goal_m, np).astype(np.float32), {}

    def step(self, action):
        self._position_m, terms, reached = step_point(self._position_m, self._goal_m, np.asarray(action), np)
        self._step += 1
        reward = float(terms["reward/progress"] + terms["reward/reach"])
        terminated = bool(reached)
        truncated = not terminated and self._step >= MAX_EPISODE_STEPS
        info = {name: float(value) for name, value in terms.items()}
        info["success"] = float(terminated)
        return observe(self._position_m, self._goal_m, np).astype(np.float32), reward, terminated, truncated, info
