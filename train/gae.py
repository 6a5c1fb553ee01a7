"""Generalized advantage estimation as a reverse lax.scan, with bootstrapping at truncation."""

import jax
import jax.numpy as jnp


def bootstrap_values(next_values, terminal_values, done):
    """Value of the state that followed each step, seen from that step. All (T, ...).

    The environment resets itself on done, so after a done step the next observation belongs to a new
    episode; the value of the real successor is V(terminal_obs) instead. Termination zeroes it later.
    """
    return jnp.where(done, terminal_values, next_values)


def compute_gae(rewards, values, successor_values, terminated, done, gamma: float, gae_lambda: float):
    """Advantages and value targets. All inputs are (T, ...) over time steps t = 0..T-1.

    rewards: r_t; values: V(s_t); successor_values: V(s_{t+1}) of the same episode (see
    bootstrap_values; for the last step the value after the rollout); terminated: s_{t+1} is
    terminal, so it is worth 0; done: terminated or truncated, so the advantage chain is cut.
    Returns (advantages, returns), both (T, ...), with returns = advantages + values.
    """
    not_terminated = 1.0 - terminated.astype(values.dtype)
    not_done = 1.0 - done.astype(values.dtype)
    deltas = rewards + gamma * not_terminated * successor_values - values  # (T, ...)

    def backward(next_advantage, step):
        delta, continues = step
        advantage = delta + gamma * gae_lambda * continues * next_advantage
        return advantage, advantage

    _, advantages = jax.lax.scan(
        backward, jnp.zeros_like(values[0]), (deltas, not_done), reverse=True
    )
    return advantages, advantages + values
