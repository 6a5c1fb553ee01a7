"""Stable-Baselines3 `VecEnv` over any mjquad vector environment.

SB3 accepts only its own VecEnv. The adapter wraps a Gymnasium-style vector env that resets
finished environments in the same step (SAME_STEP autoreset, as MjQuadVectorEnv does) and
returns batched info arrays, and turns them into SB3's conventions: `dones = terminated |
truncated`, one info dict per env, `infos[i]["terminal_observation"]` holding the last
observation of a finished episode (the returned observation is already the next episode's
first), and `infos[i]["TimeLimit.truncated"]` True when the episode ended by the time limit only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

# Keys of the vector env's infos that are not per-env values.
_SKIPPED_INFO_KEYS = ("final_obs", "final_info")


class SB3VecEnvAdapter(VecEnv):
    """SB3 VecEnv view of `vector_env` (num_envs, single_observation_space,
    single_action_space, reset(seed=...), step(actions) with SAME_STEP autoreset)."""

    def __init__(self, vector_env):
        self.vector_env = vector_env
        super().__init__(vector_env.num_envs, vector_env.single_observation_space,
                         vector_env.single_action_space)
        self._actions = None

    def reset(self) -> np.ndarray:
        # VecEnv.seed() stores one seed per env (all None when not seeded), used once.
        seeds = None if all(seed is None for seed in self._seeds) else list(self._seeds)
        self._reset_seeds()
        observations, _ = self.vector_env.reset(seed=seeds)
        return np.asarray(observations)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        observations, rewards, terminated, truncated, infos = self.vector_env.step(self._actions)
        dones = np.asarray(terminated) | np.asarray(truncated)
        return (np.asarray(observations), np.asarray(rewards, dtype=np.float32), dones,
                self._per_env_infos(infos, terminated, truncated))

    def _per_env_infos(self, infos: dict, terminated, truncated) -> list[dict]:
        columns = {key: np.asarray(value).tolist() for key, value in infos.items()
                   if key not in _SKIPPED_INFO_KEYS and not key.startswith("_")}
        per_env = [dict(zip(columns, row)) for row in zip(*columns.values())] if columns else [
            {} for _ in range(self.num_envs)]
        final_obs = infos.get("final_obs")
        for i in np.flatnonzero(np.asarray(terminated) | np.asarray(truncated)):
            per_env[i]["terminal_observation"] = np.asarray(final_obs[i])
            per_env[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return per_env

    def close(self) -> None:
        self.vector_env.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        # The vector env holds one value for all its envs.
        return [getattr(self.vector_env, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.vector_env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
        """Call the vector env's method once (it acts on every env); its result per env."""
        result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def get_images(self):
        return [None] * self.num_envs

    def _indices(self, indices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)
