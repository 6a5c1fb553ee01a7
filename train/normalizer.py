"""Running observation statistics (Welford / Chan et al. parallel merge), kept in the train state.

Written with jax.numpy because it lives inside the jitted update; an optional `axis_name` merges the
statistics of all data-parallel shards so every device normalizes with the same global numbers.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp


class RunningStats(NamedTuple):
    """Mean and population variance of every observation seen so far."""

    mean: jax.Array  # (obs_size,)
    var: jax.Array  # (obs_size,)
    count: jax.Array  # () float32, number of observations merged


def init_stats(obs_size: int) -> RunningStats:
    """Empty statistics: mean 0, variance 1 (so normalizing before any update is the identity)."""
    return RunningStats(jnp.zeros(obs_size), jnp.ones(obs_size), jnp.zeros(()))


def batch_moments(batch, axis_name=None):
    """Mean and variance over all leading axes of batch (..., obs_size), across shards if axis_name.

    Shards hold equal sample counts, so the global mean is the mean of shard means and the global
    variance is the mean of (shard variance + squared offset of the shard mean).
    """
    flat = batch.reshape(-1, batch.shape[-1])  # (B, obs_size)
    mean = flat.mean(axis=0)
    var = flat.var(axis=0)
    count = jnp.asarray(flat.shape[0], jnp.float32)
    if axis_name is not None:
        global_mean = jax.lax.pmean(mean, axis_name)
        var = jax.lax.pmean(var + (mean - global_mean) ** 2, axis_name)
        mean = global_mean
        count = jax.lax.psum(count, axis_name)
    return mean, var, count


def merge_moments(stats: RunningStats, batch_mean, batch_var, batch_count) -> RunningStats:
    """Chan et al. merge of the running statistics with one batch's moments."""
    total = stats.count + batch_count
    delta = batch_mean - stats.mean
    batch_weight = batch_count / total
    mean = stats.mean + delta * batch_weight
    # Weighted variances plus the between-groups term; at count 0 this is exactly the batch variance.
    var = stats.var * (1.0 - batch_weight) + batch_var * batch_weight + delta**2 * batch_weight * (1.0 - batch_weight)
    return RunningStats(mean, var, total)


def update_stats(stats: RunningStats, batch, axis_name=None) -> RunningStats:
    """Merge a batch of observations (..., obs_size) into the statistics."""
    return merge_moments(stats, *batch_moments(batch, axis_name))
