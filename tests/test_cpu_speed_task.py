"""The faster task math gives the same numbers: the O(N) checkpoint-store write (NumPy copy, NumPy
in place, JAX jit, and jit(vmap) of one env per call as the MJX env runs it) equals the
whole-store masked write, the gather-based depth pooling equals
block-by-block pooling, the compiled closest path point and depth pooling (task_math.c) equal
their NumPy expressions bit for bit (NaN inputs, empty search ranges and ties included), and a
batched CPU rollout with the compiled paths (the line-of-sight walk, the SDF lookups, task_math.c)
and the in-place store equals one on the NumPy expressions bit for bit; the compiled draw of
one uniform per environment equals Generator.random()."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjquad.backends.mujoco_cpu as mujoco_cpu
from mjquad.backends.mujoco_cpu import MjQuadVectorEnv
from mjquad.task.checkpoints import CheckpointStore, record_checkpoints
from mjquad.task.compiled import closest_point_on_paths, pool_depths_world
from mjquad.task.observation import BLOCK_RAYS, pool_depths
from mjquad.world.task_world import load_task_world
from mjquad.track.geometry import closest_point_on_path, path_arrays


def random_paths(rng, num_paths=5, num_points=9):
    """Paths of num_points vertices, some with repeated vertices (zero-length segments)."""
    points = np.cumsum(rng.normal(0.0, 2.0, (num_paths, num_points, 3)), axis=1)
    points[1, 3] = points[1, 2]
    points[2, 5:] = points[2, 4]
    return path_arrays(points)


def test_compiled_closest_point_equals_the_numpy_expression():
    rng = np.random.default_rng(10)
    paths = random_paths(rng)
    count = 2000
    path_id = rng.integers(0, 5, count)
    points = rng.normal(0.0, 6.0, (count, 3))
    points[:4] = np.nan
    points[4:8] = paths.points[path_id[4:8], 2]  # on a vertex: ties between two segments
    lo = rng.uniform(-5.0, 30.0, count)
    hi = lo + rng.uniform(-2.0, 10.0, count)  # some empty ranges (hi < lo)
    hi[8:12] = np.nan
    velocity = rng.normal(0.0, 3.0, (count, 3))
    velocity[12:16] *= 0.1  # below 1 m/s: the share against the path is scaled down
    velocity[16:18] = 0.0
    velocity[18] = np.nan
    for search in ((lo, hi), None, (lo, np.inf)):
        want = closest_point_on_path(track_path_of(paths, path_id), points, np, search)
        got = closest_point_on_paths(paths, path_id, points, search)
        for ours, theirs in zip(got, want):
            np.testing.assert_array_equal(ours, theirs)
        # Ranked with the direction of flight (TaskConfig.path_direction_weight_m).
        want = closest_point_on_path(track_path_of(paths, path_id), points, np, search, velocity,
                                     0.5)
        got = closest_point_on_paths(paths, path_id, points, search, velocity, 0.5)
        for ours, theirs in zip(got, want):
            np.testing.assert_array_equal(ours, theirs)


def track_path_of(paths, path_id):
    return type(paths)(*(field[path_id] for field in paths))


def test_compiled_pooling_equals_the_numpy_expression():
    context = load_task_world(["forest_0"]).context
    rng = np.random.default_rng(11)
    count = 500
    depths = rng.uniform(-3.0, 12.0, (count, 144))
    depths[rng.random((count, 144)) < 0.3] = -1.0
    depths[:, 0] = depths[:, 1]  # ties inside a block
    depths[3, 5] = np.nan
    depths[4, :] = np.nan
    quaternion = rng.normal(size=(count, 4))
    from mjquad.task.observation import rotation_matrix_from_quaternion

    rotation = rotation_matrix_from_quaternion(quaternion / np.linalg.norm(
        quaternion, axis=-1, keepdims=True))
    pooled, body = pool_depths(depths, context.ray_directions_body, 10.0)
    world = np.sum(rotation[..., None, :, :] * body[..., None, :], axis=-1)
    got = pool_depths_world(depths, BLOCK_RAYS, context.ray_directions_body, 10.0, rotation)
    for ours, theirs in zip(got, (pooled, body, world)):
        np.testing.assert_array_equal(ours, theirs)
    assert np.isnan(got[0][3]).sum() == 1 and np.isnan(got[0][4]).all()


def masked_write(store, track_id, checkpoint_index, store_uniform, probability, allowed, state,
                 next_waypoint):
    """The store update written as a whole-store masked write (what the task computed before)."""
    num_tracks, num_checkpoints = store.next_waypoint.shape[1:]
    write = (checkpoint_index >= 0) & (store_uniform < probability) & allowed
    mask = (write[:, None, None] & (np.arange(num_tracks)[None, :, None] == track_id[:, None, None])
            & (np.arange(num_checkpoints)[None, None, :] == checkpoint_index[:, None, None]))
    fields = [np.where(mask[..., None], current[:, None, None, :], stored)
              for stored, current in zip(store[:5], state)]
    return CheckpointStore(*fields, np.where(mask, next_waypoint[:, None, None],
                                             store.next_waypoint))


def random_store_update(rng, num_envs=300, num_tracks=3, num_checkpoints=7):
    store = CheckpointStore(*(rng.normal(size=(num_envs, num_tracks, num_checkpoints, k))
                              for k in (3, 4, 3, 3, 4)),
                            rng.integers(0, 5, (num_envs, num_tracks, num_checkpoints)).astype(
                                np.int32))
    track_id = rng.integers(0, num_tracks, num_envs).astype(np.int32)
    checkpoint_index = rng.integers(-1, num_checkpoints, num_envs).astype(np.int32)
    store_uniform = rng.random(num_envs)
    allowed = rng.random(num_envs) < 0.8
    state = [rng.normal(size=(num_envs, k)) for k in (3, 4, 3, 3, 4)]
    next_waypoint = rng.integers(0, 5, num_envs).astype(np.int32)
    return store, (track_id, checkpoint_index, store_uniform, 0.5, allowed, *state, next_waypoint)


def arrays(store):
    """The store's fields that hold arrays (failure_score is None: uniform starts)."""
    assert store.failure_score is None
    return [field for field in store if field is not None]


def test_row_writes_equal_the_masked_write_copy_in_place_and_jit():
    store, args = random_store_update(np.random.default_rng(0))
    want = masked_write(store, *args[:5], args[5:10], args[10])
    written = (args[1] >= 0) & (args[2] < 0.5) & args[4]
    assert 50 < written.sum() < 250  # both writes and keeps
    copied = record_checkpoints(store, *args)
    for got, expected, before in zip(arrays(copied), arrays(want), arrays(store)):
        np.testing.assert_array_equal(got, expected)
        assert got is not before
    np.testing.assert_array_equal(store.position_m, masked_write(  # the input is unchanged
        store, *args[:4], np.zeros_like(args[4]), args[5:10], args[10]).position_m)
    jitted = jax.jit(lambda s, *a: record_checkpoints(s, *a, xp=jnp), static_argnums=4)
    on_jax = jitted(jax.tree_util.tree_map(jnp.asarray, store),
                    *[jnp.asarray(a) if i != 3 else a for i, a in enumerate(args)])
    for got, expected in zip(arrays(on_jax), arrays(want)):
        np.testing.assert_allclose(np.asarray(got), expected, rtol=1e-6)  # float32 on JAX
    # As the MJX env calls it: one environment per call (a store of N = 1), jit(vmap)-ed.
    def one_env(stored, *per_env):
        one = [a[None] for a in per_env]
        written_one = record_checkpoints(jax.tree_util.tree_map(lambda a: a[None], stored),
                                         *one[:3], 0.5, *one[3:], xp=jnp)
        return jax.tree_util.tree_map(lambda a: a[0], written_one)

    vmapped = jax.jit(jax.vmap(one_env))(jax.tree_util.tree_map(jnp.asarray, store),
                                         *[jnp.asarray(a) for i, a in enumerate(args) if i != 3])
    for got, expected in zip(arrays(vmapped), arrays(want)):
        np.testing.assert_allclose(np.asarray(got), expected, rtol=1e-6)
    in_place = record_checkpoints(store, *args, in_place=True)
    for got, expected, before in zip(arrays(in_place), arrays(want), arrays(store)):
        assert got is before
        np.testing.assert_array_equal(got, expected)


def test_in_place_needs_numpy():
    store, args = random_store_update(np.random.default_rng(1), num_envs=4)
    with pytest.raises(ValueError, match="in_place"):
        record_checkpoints(jax.tree_util.tree_map(jnp.asarray, store),
                           *[jnp.asarray(a) if i != 3 else a for i, a in enumerate(args)],
                           xp=jnp, in_place=True)


def block_pooling(depths_m, directions, max_range_m):
    """Each 3 x 3 block's minimum and the direction of its first minimal ray, block by block."""
    ranged = np.where(depths_m < 0, max_range_m, np.clip(depths_m, 0.0, max_range_m))
    grid_m = ranged.reshape(-1, 12, 12)
    pooled = np.empty((grid_m.shape[0], 16))
    chosen = np.empty((grid_m.shape[0], 16, 3))
    for row in range(4):
        for col in range(4):
            block = grid_m[:, 3 * row:3 * row + 3, 3 * col:3 * col + 3].reshape(-1, 9)
            nearest = np.argmin(block, axis=-1)
            pooled[:, 4 * row + col] = block[np.arange(len(block)), nearest]
            ray = (3 * row + nearest // 3) * 12 + 3 * col + nearest % 3
            chosen[:, 4 * row + col] = directions[ray]
    return pooled, chosen


def test_pooling_equals_block_by_block_pooling_with_ties_and_misses():
    rng = np.random.default_rng(2)
    depths = np.round(rng.uniform(-1.0, 12.0, (50, 144)), 0)  # many ties, misses, far hits
    directions = rng.normal(size=(144, 3))
    want = block_pooling(depths, directions, 10.0)
    for xp in (np, jnp):
        pooled, chosen = pool_depths(xp.asarray(depths), xp.asarray(directions), 10.0, xp)
        np.testing.assert_allclose(np.asarray(pooled), want[0], rtol=1e-6)
        np.testing.assert_allclose(np.asarray(chosen), want[1], rtol=1e-6)
    pooled, chosen = pool_depths(depths, directions, 10.0)
    np.testing.assert_array_equal(pooled, want[0])
    np.testing.assert_array_equal(chosen, want[1])


def rollout(num_envs=64, steps=120):
    env = MjQuadVectorEnv(["forest_0"], num_envs, nthread=2)
    rng = np.random.default_rng(3)
    observations, _ = env.reset(seed=5)
    records = [observations]
    hover = 2.0 * env.world.platform.hover_thrust_n / env.world.platform.collective_thrust_max_n - 1
    for _ in range(steps):
        actions = np.clip(rng.normal(0.0, 0.3, (num_envs, 4)) + [hover, 0, 0, 0], -1, 1)
        observations, rewards, terminated, truncated, _ = env.step(actions)
        records += [observations, rewards, terminated, truncated]
    return records, env.runner.checkpoints


def test_cpu_rollout_equals_the_numpy_expressions_bit_for_bit(monkeypatch):
    fast, fast_store = rollout()
    # The reference: the array version of the visible-point search and a copied store.
    task_step = mujoco_cpu.task_step

    def plain_task_step(*args, **kwargs):
        kwargs.update(nthread=1, checkpoints_in_place=False, compiled=False)
        return task_step(*args, **kwargs)

    monkeypatch.setattr(mujoco_cpu, "task_step", plain_task_step)
    plain, plain_store = rollout()
    assert sum(int(np.sum(r)) for r in fast[3::4]) > 10  # episodes ended and were reset
    for ours, theirs in zip(fast, plain):
        np.testing.assert_array_equal(ours, theirs)
    for ours, theirs in zip(fast_store, plain_store):
        np.testing.assert_array_equal(ours, theirs)
    # Some checkpoints were stored along the way.
    assert np.any(fast_store.velocity_mps != 0.0)


def test_compiled_uniform_draws_equal_generator_random():
    from mjquad.backends.uniform_draws import UniformDraws

    seeds = [3, 5, 3, None, 123456789]
    ours = [np.random.default_rng(s if s is not None else 7) for s in seeds]
    theirs = [np.random.default_rng(s if s is not None else 7) for s in seeds]
    draws = UniformDraws(ours)
    for step in range(50):
        np.testing.assert_array_equal(draws.draw(), [rng.random() for rng in theirs])
        if step % 7 == 0:  # other draws in between keep both streams in step
            for a, b in zip(ours, theirs):
                np.testing.assert_array_equal(a.normal(size=3), b.normal(size=3))
                assert a.integers(0, 10) == b.integers(0, 10)
    for a, b in zip(ours, theirs):
        assert a.bit_generator.state == b.bit_generator.state
