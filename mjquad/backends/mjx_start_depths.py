"""Depth at episode starts without a ray cast at reset, for the MJX backend.

A jitted, vmapped step cannot cast rays only for the environments that reset: every branch runs
for every environment. Casting 144 rays for a possible reset would double the step's main cost.
The first observation needs only the 16 min-pooled depths of the start state, and every start is
a state whose depth is already known:
- a track start: fixed per track, cast once at construction;
- a stored checkpoint: the state of a past step, whose pooled depth was computed in that step
  (the initial hover states are cast once at construction).
So the backend keeps the pooled depth next to each stored checkpoint state, (N, T, C, 16), and
hands begin_episodes a 144-ray array in which every ray of a block carries the block's pooled
distance: min-pooling it returns the stored values exactly.

The row write mirrors mjquad.task.checkpoints.record_checkpoints, and a start reads the row of
the checkpoint that sample_episode_starts picked (EpisodeStart.checkpoint);
tests/test_env_mjx_start_depths.py checks the looked-up start depths against a cast.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjquad.task.checkpoints import checkpoint_writes, write_store_rows
from mjquad.task.observation import DEPTH_GRID_SIZE, DEPTH_POOL_SIZE, POOLED_GRID_SIZE

# Block of each ray of the row-major 12 x 12 grid in the row-major 4 x 4 pooled grid. (144,)
_ROW, _COLUMN = np.divmod(np.arange(DEPTH_GRID_SIZE * DEPTH_GRID_SIZE), DEPTH_GRID_SIZE)
RAY_BLOCK = (_ROW // DEPTH_POOL_SIZE) * POOLED_GRID_SIZE + _COLUMN // DEPTH_POOL_SIZE


def expand_pooled(pooled_m):
    """(..., 16) pooled distances -> (..., 144) rays, each holding its block's distance (m)."""
    return pooled_m[..., RAY_BLOCK]


def record_checkpoint_depths(store_depths_m, track_id, checkpoint_index, store_uniform,
                             store_probability: float, allowed, pooled_m):
    """Write pooled_m (N, 16) where record_checkpoints writes the state.

    store_depths_m: (N, T, C, 16); track_id, checkpoint_index (-1: none): (N,) int;
    store_uniform: (N,); allowed: bool (N,). Returns the updated (N, T, C, 16).
    """
    write = checkpoint_writes(checkpoint_index, store_uniform, store_probability, allowed)
    return write_store_rows(store_depths_m, pooled_m, write, track_id, checkpoint_index, jnp)


def start_depths(track_start_m, checkpoint_depths_m, track_id, checkpoint_index,
                 from_checkpoint):
    """Pooled depth (N, 16) of episode starts: the stored checkpoint's or the track start's.

    track_start_m: (T, 16); checkpoint_depths_m: (N, T, C, 16); track_id, checkpoint_index: (N,)
    int; from_checkpoint: bool (N,).
    """
    env = jnp.arange(track_id.shape[0])
    stored = checkpoint_depths_m[env, track_id, checkpoint_index]  # (N, 16)
    return jnp.where(from_checkpoint[:, None], stored, track_start_m[track_id])
