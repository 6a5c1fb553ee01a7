"""GAE: the reverse scan equals a plain Python loop; truncation bootstraps, termination does not."""

import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mjquad_train.gae import bootstrap_values, compute_gae

GAMMA, LAMBDA = 0.99, 0.95


def gae_loop(rewards, values, successor_values, terminated, done, gamma, lam):
    """Textbook GAE, one environment at a time, one step at a time."""
    steps, envs = rewards.shape
    advantages = np.zeros((steps, envs))
    for env in range(envs):
        running = 0.0
        for t in reversed(range(steps)):
            delta = rewards[t, env] + gamma * (1 - terminated[t, env]) * successor_values[t, env] - values[t, env]
            running = delta + gamma * lam * (1 - done[t, env]) * running
            advantages[t, env] = running
    return advantages


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), steps=st.integers(1, 12), envs=st.integers(1, 4))
def test_scan_matches_python_loop(seed, steps, envs):
    rng = np.random.default_rng(seed)
    rewards, values, successor = (rng.normal(size=(steps, envs)) for _ in range(3))
    terminated = (rng.random((steps, envs)) < 0.2).astype(np.float32)
    truncated = (rng.random((steps, envs)) < 0.2).astype(np.float32) * (1 - terminated)
    done = np.maximum(terminated, truncated)
    advantages, returns = compute_gae(
        jnp.asarray(rewards), jnp.asarray(values), jnp.asarray(successor), jnp.asarray(terminated), jnp.asarray(done),
        GAMMA, LAMBDA,
    )
    expected = gae_loop(rewards, values, successor, terminated, done, GAMMA, LAMBDA)
    np.testing.assert_allclose(np.asarray(advantages), expected, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(np.asarray(returns), expected + values, rtol=1e-5, atol=1e-5)


def test_truncation_bootstraps_with_terminal_value_and_termination_does_not():
    # One env, 3 steps: step 0 truncated (episode A ends by time limit), step 1 normal, step 2 terminated.
    rewards = jnp.array([[1.0], [2.0], [3.0]])
    values = jnp.array([[0.5], [0.25], [0.75]])
    next_values = jnp.array([[0.25], [0.75], [9.0]])  # V(obs_{t+1}); obs_1 already belongs to episode B
    terminal_values = jnp.array([[4.0], [7.0], [8.0]])  # V(terminal_obs); used only where done
    terminated = jnp.array([[0.0], [0.0], [1.0]])
    done = jnp.array([[1.0], [0.0], [1.0]])
    successor = bootstrap_values(next_values, terminal_values, done)
    np.testing.assert_allclose(np.asarray(successor)[:, 0], [4.0, 0.75, 8.0])
    advantages, _ = compute_gae(rewards, values, successor, terminated, done, GAMMA, LAMBDA)
    a2 = 3.0 - 0.75  # terminated: no bootstrap
    a1 = 2.0 + GAMMA * 0.75 - 0.25 + GAMMA * LAMBDA * a2
    a0 = 1.0 + GAMMA * 4.0 - 0.5  # truncated: V(terminal_obs), chain cut from episode B
    np.testing.assert_allclose(np.asarray(advantages)[:, 0], [a0, a1, a2], rtol=1e-6)
