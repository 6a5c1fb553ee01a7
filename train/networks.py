"""Actor and critic MLPs as plain JAX pytrees, and the diagonal Gaussian policy.

Parameters are nested dicts/lists of arrays, so they checkpoint, shard and export without a
network library. The forward pass is mjquad.policy.mlp_forward, the one the shipped NumPy policy uses.
"""

import math

import jax
import jax.numpy as jnp

from mjquad.policy import mlp_forward


def init_mlp(rng, sizes, last_layer_scale: float):
    """Orthogonal init (gain sqrt 2 for hidden layers, `last_layer_scale` for the last), zero biases.

    sizes: (in, hidden..., out). Returns [{"weight": (in_i, out_i), "bias": (out_i,)}, ...].
    """
    keys = jax.random.split(rng, len(sizes) - 1)
    layers = []
    for index, (key, fan_in, fan_out) in enumerate(zip(keys, sizes[:-1], sizes[1:])):
        gain = last_layer_scale if index == len(sizes) - 2 else math.sqrt(2.0)
        weight = jax.nn.initializers.orthogonal(scale=gain)(key, (fan_in, fan_out), jnp.float32)
        layers.append({"weight": weight, "bias": jnp.zeros(fan_out, jnp.float32)})
    return layers


def init_actor_critic(rng, obs_size: int, action_size: int, policy_hidden, value_hidden, init_log_std: float):
    """Parameters {"policy": {"layers", "log_std"}, "value": {"layers"}}."""
    policy_key, value_key = jax.random.split(rng)
    return {
        "policy": {
            # A small last layer starts the policy near zero mean action (CleanRL's 0.01).
            "layers": init_mlp(policy_key, (obs_size, *policy_hidden, action_size), 0.01),
            "log_std": jnp.full(action_size, init_log_std, jnp.float32),
        },
        "value": {"layers": init_mlp(value_key, (obs_size, *value_hidden, 1), 1.0)},
    }


def _pairs(layers):
    return [(layer["weight"], layer["bias"]) for layer in layers]


def policy_mean(policy_params, obs_norm, activation: str):
    """Gaussian mean (..., action_size) for normalized observations (..., obs_size)."""
    return mlp_forward(_pairs(policy_params["layers"]), obs_norm, activation, jnp)


def value(value_params, obs_norm, activation: str):
    """State value (...,) for normalized observations (..., obs_size)."""
    return mlp_forward(_pairs(value_params["layers"]), obs_norm, activation, jnp)[..., 0]


def gaussian_log_prob(mean, log_std, action):
    """Log density of a diagonal Gaussian, summed over the last axis. (..., A) -> (...)."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - 0.5 * math.log(2.0 * math.pi), axis=-1)


def gaussian_entropy(log_std):
    """Entropy of a diagonal Gaussian with state-independent log_std (A,) -> ()."""
    return jnp.sum(log_std + 0.5 * math.log(2.0 * math.pi * math.e))
