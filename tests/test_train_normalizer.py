"""Running observation statistics equal NumPy's mean/var of everything seen, also across shards."""

import jax
import jax.numpy as jnp
import numpy as np

from mjquad_train.normalizer import init_stats, update_stats


def test_running_stats_match_numpy_over_many_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(loc=3.0, scale=[0.1, 2.0, 50.0], size=(n, 3)) for n in (1, 7, 64, 300)]
    stats = init_stats(3)
    for batch in batches:
        stats = update_stats(stats, jnp.asarray(batch, jnp.float32))
    everything = np.concatenate(batches)
    np.testing.assert_allclose(np.asarray(stats.mean), everything.mean(0), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.var), everything.var(0), rtol=1e-4)
    assert float(stats.count) == len(everything)


def test_sharded_update_equals_update_with_the_whole_batch():
    rng = np.random.default_rng(1)
    batch = jnp.asarray(rng.normal(size=(4, 10, 2)) * [1.0, 5.0] + [0.0, 2.0], jnp.float32)  # (shards, B, 2)
    prior = update_stats(init_stats(2), jnp.asarray(rng.normal(size=(5, 2)), jnp.float32))
    sharded = jax.vmap(lambda part: update_stats(prior, part, axis_name="shards"), axis_name="shards")(batch)
    whole = update_stats(prior, batch.reshape(-1, 2))
    np.testing.assert_allclose(np.asarray(sharded.mean[0]), np.asarray(whole.mean), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(sharded.var[3]), np.asarray(whole.var), rtol=1e-5)
    assert float(sharded.count[0]) == 45.0
