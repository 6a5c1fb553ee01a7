"""Environment lookup for the trainers: an ID to a functional (MJX) env or an SB3 VecEnv.

PointReach-v0 is the trainers' own smoke-test task; every other ID goes to the package's backends
(mjquad.backends.mjx for JAX PPO, mjquad.backends.sb3_vec for SB3 PPO).
"""

from __future__ import annotations

import dataclasses
import importlib

TOY_ENV_ID = "PointReach-v0"


class UnknownEnvError(ValueError):
    """No backend provides the requested environment ID."""


def _backend(module_name: str, env_id: str):
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        raise UnknownEnvError(f"env '{env_id}': backend {module_name} is not available ({error})") from None


def make_functional_env(env_id: str, **env_kwargs):
    """A single functional env (reset(rng), step(state, action)) for JAX PPO; env_kwargs go to
    mjquad.backends.mjx.make_env (tracks=[...], task config overrides)."""
    if env_id == TOY_ENV_ID:
        from mjquad_train.toy_env import PointReachJax

        return PointReachJax()
    return _backend("mjquad.backends.mjx", env_id).make_env(env_id, **env_kwargs)


def make_vec_env(env_id: str, n_envs: int, seed: int, **env_kwargs):
    """An SB3 VecEnv of n_envs copies for SB3 PPO; env_kwargs go to the ID's vector entry point
    (tracks=[...], task config overrides)."""
    if env_id == TOY_ENV_ID:
        from stable_baselines3.common.vec_env import DummyVecEnv

        from mjquad_train.toy_env import PointReachGym

        venv = DummyVecEnv([PointReachGym for _ in range(n_envs)])
        venv.seed(seed)
        return venv
    import gymnasium

    from mjquad.backends.sb3_vec import SB3VecEnvAdapter

    vector_env = gymnasium.make_vec(env_id, num_envs=n_envs, vectorization_mode="vector_entry_point",
                                    **env_kwargs)
    venv = SB3VecEnvAdapter(vector_env)
    venv.seed(seed)
    return venv


def env_descriptions(env) -> tuple[dict, dict]:
    """(env config, platform params) of an env for the policy file (mjquad.policy): every field of
    its TaskConfig and of its Platform as JSON values; empty for an env without them (the toy)."""
    from mjquad.task.config import TaskConfig, task_config_dict

    target = getattr(env, "unwrapped", env)
    config = getattr(target, "config", None)
    platform = getattr(target, "platform_params", None)
    if dataclasses.is_dataclass(platform):
        platform = dataclasses.asdict(platform)
    return (task_config_dict(config) if isinstance(config, TaskConfig) else {},
            dict(platform or {}))


def at_progress(env_config: dict, progress: float) -> dict:
    """The env config of a policy exported at `progress` (mjquad.task.curriculum.training_progress):
    its TaskConfig's training_progress is the run's, the one place a policy file records it (an
    env without a TaskConfig, the toy, records only that field)."""
    return {**env_config, "training_progress": float(progress)}
