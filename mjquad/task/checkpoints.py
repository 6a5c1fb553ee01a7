"""Checkpoint resets, track sampling and drag randomization (thesis §4.3, §4.3.1), for NumPy and
jax.numpy.

Every environment keeps its own store of checkpoint states, (N envs, T tracks, C checkpoints).
It starts as hover states at the checkpoints' path points (`initial_checkpoint_store`). When an
environment passes checkpoint c of its track, it stores its current state there with probability
`checkpoint_store_probability` (`record_checkpoints`). On reset it starts from a random stored
checkpoint with probability `reset_probability` (0 in evaluation), otherwise from the track's
start (`sample_episode_starts`). Randomness comes in as uniform samples in [0, 1) drawn by the
caller (`draw_reset_uniforms` for NumPy; jax.random.uniform of the same shapes for JAX), so both
backends run this same code.

Failure-focused starts (TaskConfig.checkpoint_failure_focus, our deviation from the thesis; 0,
the thesis's uniform pick, by default): the store then also keeps, per environment, track and
checkpoint, a recency-weighted count of the episodes that failed a little past it
(`record_failures`: each ended episode decays its track's row, a failed one adds 1 at the
checkpoint `checkpoint_failure_lookback_m` behind the furthest point it reached). That fraction
of the checkpoint starts is drawn in proportion to the counts (`pick_checkpoint`), so training
starts more often just before the places where the policy fails: a reverse curriculum that
follows the policy as it learns.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mjquad.task.observation import yaw_quaternion
from mjquad.task.tracks import TrackBank

NUM_ROTORS = 4


class CheckpointStore(NamedTuple):
    """Stored physics and task state per environment, track and checkpoint."""

    position_m: object  # (N, T, C, 3) world
    quaternion: object  # (N, T, C, 4) [w, x, y, z] body to world
    velocity_mps: object  # (N, T, C, 3) world
    body_rates_radps: object  # (N, T, C, 3) body frame
    rotor_speeds_radps: object  # (N, T, C, 4)
    next_waypoint: object  # (N, T, C) int32
    # (N, T, C) recency-weighted failures just past each checkpoint (record_failures); None where
    # starts are uniform (checkpoint_failure_focus 0).
    failure_score: object = None


class ResetUniforms(NamedTuple):
    """Uniform samples in [0, 1) that decide one reset per environment."""

    track: object  # (N,) which enabled track
    from_checkpoint: object  # (N,) start from a checkpoint when < reset probability
    checkpoint: object  # (N,) which valid checkpoint
    drag: object  # (N, 3) drag coefficient within its range


class EpisodeStart(NamedTuple):
    """Initial state of an episode per environment."""

    track_id: object  # (N,) int32
    position_m: object  # (N, 3)
    quaternion: object  # (N, 4)
    velocity_mps: object  # (N, 3)
    body_rates_radps: object  # (N, 3)
    rotor_speeds_radps: object  # (N, 4)
    next_waypoint: object  # (N,) int32
    arclength_m: object  # (N,) guiding-path arclength the episode starts at, m
    drag_coefficients: object  # (N, 3) N s/m
    from_checkpoint: object  # (N,) bool
    checkpoint: object = None  # (N,) int32, the stored checkpoint a start from one restores


def draw_reset_uniforms(rng: np.random.Generator, num_envs: int) -> ResetUniforms:
    """NumPy draw of the uniforms of `num_envs` resets."""
    return ResetUniforms(
        track=rng.random(num_envs),
        from_checkpoint=rng.random(num_envs),
        checkpoint=rng.random(num_envs),
        drag=rng.random((num_envs, 3)),
    )


def initial_checkpoint_store(bank: TrackBank, num_envs: int, hover_rotor_speed_radps: float,
                             xp=np, keep_failures: bool = False) -> CheckpointStore:
    """Hover states at every checkpoint of every track, the same for each environment;
    keep_failures: with a zero failure score per checkpoint (failure-focused starts)."""
    lead = (num_envs,) + tuple(bank.checkpoint_yaw_rad.shape)  # (N, T, C)
    position = xp.broadcast_to(xp.asarray(bank.checkpoint_position_m), lead + (3,))
    quaternion = xp.broadcast_to(yaw_quaternion(xp.asarray(bank.checkpoint_yaw_rad), xp),
                                 lead + (4,))
    return CheckpointStore(
        position_m=xp.array(position),
        quaternion=xp.array(quaternion),
        velocity_mps=xp.zeros(lead + (3,)),
        body_rates_radps=xp.zeros(lead + (3,)),
        rotor_speeds_radps=xp.full(lead + (NUM_ROTORS,), hover_rotor_speed_radps),
        next_waypoint=xp.array(xp.broadcast_to(xp.asarray(bank.checkpoint_next_waypoint), lead)),
        failure_score=xp.zeros(lead) if keep_failures else None,
    )


def checkpoint_behind(bank: TrackBank, arclength_m, xp=np):
    """Index of the last checkpoint at or behind arclength_m, int32: checkpoint c sits at
    arclength (c + 1) * spacing, so -1 before the first. Not capped at the track's count."""
    return xp.floor(arclength_m / bank.checkpoint_spacing_m).astype(xp.int32) - 1


def passed_checkpoint(bank: TrackBank, track_id, prev_arclength_m, arclength_m, xp=np):
    """Index of the checkpoint passed this step (moving forward along the path), or -1. (N,).

    Steps are much shorter than the checkpoint spacing, so at most one is passed per step.
    """
    index_now = checkpoint_behind(bank, arclength_m, xp)
    index_before = checkpoint_behind(bank, prev_arclength_m, xp)
    valid = (index_now > index_before) & (index_now >= 0) & (
        index_now < bank.checkpoint_count[track_id])
    return xp.where(valid, index_now, -1)


def checkpoint_writes(checkpoint_index, store_uniform, store_probability: float, allowed):
    """Where a step stores its state (N,) bool: a checkpoint was passed (index >= 0), the draw
    store_uniform (N,) fell below store_probability, and `allowed` (e.g. not crashed)."""
    return (checkpoint_index >= 0) & (store_uniform < store_probability) & allowed


def write_store_rows(stored, current, write, track_id, checkpoint_index, xp=np):
    """stored (N, T, C, ...) with row [env, track_id, checkpoint_index] set to current (N, ...)
    where `write` (N,); the given array is left as it was. Each environment touches its one row
    (the row of checkpoint 0 keeps its value where nothing is written), so a step costs O(N)
    rather than the size of the store: with JAX a scatter of one row per environment, which
    jits and vmaps, where a masked select would rewrite all T x C rows every step (the store is
    most of an MJX env's state; README "Benchmarks")."""
    rows = (xp.arange(write.shape[0]), track_id, xp.maximum(checkpoint_index, 0))
    kept = stored[rows]  # (N, ...)
    flag = write.reshape(write.shape + (1,) * (kept.ndim - 1))
    updated = xp.where(flag, current, kept).astype(stored.dtype)
    if xp is np:
        stored = stored.copy()
        stored[rows] = updated
        return stored
    # Every env owns its row: the indices are unique, and sorted by env.
    return stored.at[rows].set(updated, unique_indices=True, indices_are_sorted=True)


def record_checkpoints(store: CheckpointStore, track_id, checkpoint_index, store_uniform,
                       store_probability: float, allowed, position_m, quaternion, velocity_mps,
                       body_rates_radps, rotor_speeds_radps, next_waypoint, xp=np,
                       in_place: bool = False):
    """Store the current state at the passed checkpoint, with probability store_probability.

    track_id, checkpoint_index (-1: none), next_waypoint: int (N,); store_uniform: (N,) in [0, 1);
    allowed: bool (N,), e.g. not crashed this step. State arrays are (N, k).
    Returns the updated store; the given one is left as it was, except with in_place (NumPy
    only), which writes into the given arrays and returns them (no copy of the whole store).

    Each environment rewrites one row of its store, [env, track, checkpoint] (write_store_rows).
    """
    write = checkpoint_writes(checkpoint_index, store_uniform, store_probability, allowed)
    if in_place and xp is not np:
        raise ValueError(f"record_checkpoints: in_place=True needs NumPy arrays, got xp={xp}")
    if in_place:
        # Only the rows written change; each env owns its row, so no two writes meet.
        envs = np.flatnonzero(write)
        rows = (envs, np.asarray(track_id)[envs], np.asarray(checkpoint_index)[envs])

        def put(stored, current):
            stored[rows] = np.asarray(current)[envs]
            return stored
    else:
        def put(stored, current):
            return write_store_rows(stored, current, write, track_id, checkpoint_index, xp)

    return store._replace(
        position_m=put(store.position_m, position_m),
        quaternion=put(store.quaternion, quaternion),
        velocity_mps=put(store.velocity_mps, velocity_mps),
        body_rates_radps=put(store.body_rates_radps, body_rates_radps),
        rotor_speeds_radps=put(store.rotor_speeds_radps, rotor_speeds_radps),
        next_waypoint=put(store.next_waypoint, next_waypoint),
    )


def failed_checkpoint(bank: TrackBank, track_id, furthest_arclength_m, lookback_m: float, xp=np):
    """The checkpoint lookback_m behind the furthest arclength an episode reached (N,) int32;
    -1 where that lies before the first checkpoint (the track start covers it)."""
    index = xp.minimum(checkpoint_behind(bank, furthest_arclength_m - lookback_m, xp),
                       bank.checkpoint_count[track_id] - 1)
    return xp.where(index >= 0, index, -1)


def record_failures(scores, track_id, ended, failed_index, decay: float, xp=np,
                    in_place: bool = False):
    """scores (N, T, C) after the episodes that ended this step: where `ended` (N,) bool, the
    row of the env's track decays by `decay`, and failed_index (N,) int (-1: none; see
    failed_checkpoint) gains 1. Other rows are left as they were; the given array too, except
    with in_place (NumPy only). Each env rewrites its one row, [env, track]."""
    env = xp.arange(track_id.shape[0])
    row = scores[env, track_id]  # (N, C)
    hit = (xp.arange(row.shape[-1])[None, :] == failed_index[:, None]).astype(row.dtype)
    updated = xp.where(ended[:, None], decay * row + hit, row).astype(scores.dtype)
    if xp is np:
        scores = scores if in_place else scores.copy()
        scores[env, track_id] = updated
        return scores
    if in_place:
        raise ValueError(f"record_failures: in_place=True needs NumPy arrays, got xp={xp}")
    return scores.at[env, track_id].set(updated, unique_indices=True, indices_are_sorted=True)


def pick_checkpoint(count, uniform, scores=None, focused=None, xp=np):
    """Which stored checkpoint a start from one restores. (N,) int32.

    count: (N,) valid checkpoints of each env's track; uniform: (N,) in [0, 1). Uniformly over
    the valid ones, floor(uniform * count) (thesis §4.3); where `focused` (N,) bool and the env's
    row of scores (N, C) has a positive valid entry, in proportion to the scores instead (the
    same uniform through their cumulative sum).
    """
    uniform_pick = xp.minimum(xp.floor(uniform * count), count - 1).astype(xp.int32)
    if scores is None:
        return uniform_pick
    slots = xp.arange(scores.shape[-1])[None, :]
    weights = xp.where(slots < count[:, None], scores, 0.0)  # scores are >= 0
    total = xp.sum(weights, axis=-1)  # (N,)
    cumulative = xp.cumsum(weights, axis=-1)
    # Entries of zero weight never come first: their cumulative sum equals the one before.
    weighted_pick = xp.sum(cumulative <= (uniform * total)[:, None], axis=-1)
    last_positive = scores.shape[-1] - 1 - xp.argmax((weights > 0)[:, ::-1], axis=-1)
    weighted_pick = xp.minimum(weighted_pick, last_positive).astype(xp.int32)  # rounding at 1
    return xp.where(focused & (total > 0), weighted_pick, uniform_pick)


def pick_enabled(enabled, uniform, xp=np):
    """Index of the k-th True entry of enabled, k = floor(uniform * count). (N,) int32.

    enabled: (T,) bool, the same for every environment, or (N, T), one mask per environment."""
    enabled = xp.asarray(enabled)
    count = xp.sum(enabled, axis=-1)  # () or (N,)
    k = xp.minimum(xp.floor(uniform * count), count - 1)  # (N,)
    running = xp.cumsum(enabled, axis=-1)  # (T,) or (N, T)
    running = running[None, :] if running.ndim == 1 else running
    return xp.argmax(running > k[:, None], axis=-1).astype(xp.int32)


def sample_episode_starts(bank: TrackBank, store: CheckpointStore, uniforms: ResetUniforms,
                          enabled_tracks, reset_probability: float,
                          hover_rotor_speed_radps: float, drag_low, drag_high,
                          xp=np, failure_focus: float = 0.0) -> EpisodeStart:
    """Draw each environment's track and initial state.

    enabled_tracks: bool (T,), the train or eval set (at least one True), or (N, T) per
    environment; reset_probability: chance
    to start from a stored checkpoint; drag_low, drag_high: (3,) N s/m, equal for no randomization;
    failure_focus: the fraction of the checkpoint starts picked by the store's failure scores
    (pick_checkpoint; needs a store that keeps them), the rest uniformly.
    """
    num_envs = uniforms.track.shape[0]
    track = pick_enabled(enabled_tracks, uniforms.track, xp)  # (N,)
    env = xp.arange(num_envs)
    from_checkpoint = uniforms.from_checkpoint < reset_probability  # (N,)
    scores = focused = None
    if failure_focus > 0:
        if store.failure_score is None:
            raise ValueError("sample_episode_starts: failure_focus > 0 needs a store with "
                             "failure scores (initial_checkpoint_store(..., keep_failures=True))")
        scores = store.failure_score[env, track]  # (N, C)
        # The draw that makes a start a checkpoint one also splits those starts: below
        # reset_probability * failure_focus the pick follows the failures.
        focused = uniforms.from_checkpoint < reset_probability * failure_focus
    checkpoint = pick_checkpoint(bank.checkpoint_count[track], uniforms.checkpoint, scores,
                                 focused, xp)

    def choose(stored, default):
        saved = stored[env, track, checkpoint]
        flag = from_checkpoint.reshape(from_checkpoint.shape + (1,) * (saved.ndim - 1))
        return xp.where(flag, saved, default)

    zeros3 = xp.zeros((num_envs, 3))
    drag_low = xp.asarray(drag_low)
    drag_high = xp.asarray(drag_high)
    return EpisodeStart(
        track_id=track,
        position_m=choose(store.position_m, bank.start_position_m[track]),
        quaternion=choose(store.quaternion, yaw_quaternion(bank.start_yaw_rad[track], xp)),
        velocity_mps=choose(store.velocity_mps, bank.start_velocity_mps[track]),
        body_rates_radps=choose(store.body_rates_radps, zeros3),
        rotor_speeds_radps=choose(store.rotor_speeds_radps,
                                  xp.full((num_envs, NUM_ROTORS), hover_rotor_speed_radps)),
        next_waypoint=choose(store.next_waypoint, xp.zeros(num_envs, dtype=xp.int32)).astype(
            xp.int32),
        # Track starts sit at the path's start; checkpoint c at arclength (c + 1) * spacing.
        arclength_m=xp.where(from_checkpoint, (checkpoint + 1) * bank.checkpoint_spacing_m, 0.0),
        drag_coefficients=drag_low + uniforms.drag * (drag_high - drag_low),
        from_checkpoint=from_checkpoint,
        checkpoint=checkpoint,
    )


def drag_range(platform, randomize: bool):
    """(low (3,), high (3,)) drag coefficients (N s/m): nominal * (1 -+ r), or nominal twice."""
    nominal = np.asarray(platform.drag_coeff_n_s_per_m, dtype=np.float64)
    spread = platform.drag_randomization_rel if randomize else 0.0
    return nominal * (1.0 - spread), nominal * (1.0 + spread)
