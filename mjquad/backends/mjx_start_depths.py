"""Depth at episode starts without a ray cast at reset, for the MJX backend.

A jitted, vmapped step cannot cast rays only for the environments that reset: every branch runs
for every environment. Casting 144 rays for a possible reset would double the step's main cost.
The first observation needs only the min-pooled depths of the start state (16 blocks, 36 for
depth_heading_fine), and every start is
a state whose depth is already known:
- a track start: fixed per track, cast once at construction;
- a stored checkpoint: the state of a past step, whose pooled depth was computed in that step
  (the initial hover states are cast once at construction).
So the backend keeps the pooled depth next to each stored checkpoint state, (N, T, C, B), and
hands begin_episodes a 144-ray array in which every ray of a block carries the block's pooled
distance: min-pooling it with the same blocks returns the stored values exactly.

The row write mirrors mjquad.task.checkpoints.record_checkpoints, and a start reads the row of
the checkpoint that sample_episode_starts picked (EpisodeStart.checkpoint);
tests/test_env_mjx_start_depths.py checks the looked-up start depths against a cast.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from mjquad.task.checkpoints import checkpoint_writes, write_store_rows
from mjquad.task.observation import DEPTH_GRID_SIZE


def ray_blocks(num_blocks: int) -> np.ndarray:
    """Block of each ray of the row-major 12 x 12 grid in the row-major grid of num_blocks square
    blocks (16: 4 x 4, 36: 6 x 6; mjquad.task.observation.block_ray_indices). (144,)"""
    side = int(round(num_blocks ** 0.5))
    if side * side != num_blocks or DEPTH_GRID_SIZE % side:
        raise ValueError(f"start depths: {num_blocks} pooled values are no square grid of "
                         f"blocks of the {DEPTH_GRID_SIZE} x {DEPTH_GRID_SIZE} rays")
    row, column = np.divmod(np.arange(DEPTH_GRID_SIZE * DEPTH_GRID_SIZE), DEPTH_GRID_SIZE)
    pool_size = DEPTH_GRID_SIZE // side
    return (row // pool_size) * side + column // pool_size


def expand_pooled(pooled_m):
    """(..., B) pooled distances -> (..., 144) rays, each holding its block's distance (m)."""
    return pooled_m[..., ray_blocks(pooled_m.shape[-1])]


def record_checkpoint_depths(store_depths_m, track_id, checkpoint_index, store_uniform,
                             store_probability: float, allowed, pooled_m):
    """Write pooled_m (N, B) where record_checkpoints writes the state.

    store_depths_m: (N, T, C, B); track_id, checkpoint_index (-1: none): (N,) int;
    store_uniform: (N,); allowed: bool (N,). Returns the updated (N, T, C, B).
    """
    write = checkpoint_writes(checkpoint_index, store_uniform, store_probability, allowed)
    return write_store_rows(store_depths_m, pooled_m, write, track_id, checkpoint_index, jnp)


def start_depths(track_start_m, checkpoint_depths_m, track_id, checkpoint_index,
                 from_checkpoint):
    """Pooled depth (N, B) of episode starts: the stored checkpoint's or the track start's.

    track_start_m: (T, B); checkpoint_depths_m: (N, T, C, B); track_id, checkpoint_index: (N,)
    int; from_checkpoint: bool (N,).
    """
    env = jnp.arange(track_id.shape[0])
    stored = checkpoint_depths_m[env, track_id, checkpoint_index]  # (N, B)
    return jnp.where(from_checkpoint[:, None], stored, track_start_m[track_id])
