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


def _as_dict(value) -> dict:
    if value is None:
        return {}
    if dataclasses.is_dataclass(value):
        return dataclasses.asdict(value)
    return dict(value)


def env_descriptions(env) -> tuple[dict, dict]:
    """(env config, platform params) of an env for the policy file, when the env exposes them."""
    target = getattr(env, "unwrapped", env)
    return _as_dict(getattr(target, "config", None)), _as_dict(getattr(target, "platform_params", None))
