"""Depth at episode starts is looked up, not cast (mjquad.backends.mjx_start_depths): the lookup
equals a cast at the start state, and the depth store is written exactly where the checkpoint
store is."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjquad  # noqa: F401
from mjquad.backends.mjx import make_env
from mjquad.backends.mjx_start_depths import (
    expand_pooled,
    ray_blocks,
    record_checkpoint_depths,
)
from mjquad.task.checkpoints import (
    CheckpointStore,
    ResetUniforms,
    record_checkpoints,
    sample_episode_starts,
)
from mjquad.task.observation import observation_block_rays, pool_depths
from mjquad.task.tracks import bank_as, build_track_bank
from mjquad.world.tracks import load_track

TRACK = "obstacle_course_2"
ENV_ID = "MjQuad-ObstacleCourse-v0"


@pytest.mark.parametrize("observation, first_row, second_block_row_ray, counts", [
    # 3 x 3 rays a block: ray row 3 starts block row 1 (block 4 at ray 36).
    ("depth", [0, 0, 0, 1, 1, 1, 2, 2, 2, 3, 3, 3], 36, [9] * 16),
    # 2 x 2 rays a block (depth_heading_fine): ray row 2 starts block row 1 (block 6 at ray 24).
    ("depth_heading_fine", [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5], 24, [4] * 36),
])
def test_ray_blocks_follow_the_row_major_pooling(observation, first_row, second_block_row_ray, counts):
    num_blocks = len(counts)
    side = int(np.sqrt(num_blocks))
    blocks = ray_blocks(num_blocks)
    assert blocks[:12].tolist() == first_row
    assert blocks[second_block_row_ray] == side and blocks[143] == num_blocks - 1
    assert np.bincount(blocks).tolist() == counts
    pooled = jnp.arange(num_blocks, dtype=jnp.float32) * 0.25 + 0.125
    directions = np.tile([1.0, 0.0, 0.0], (144, 1))
    again, _ = pool_depths(expand_pooled(pooled), directions, 10.0, jnp,
                           observation_block_rays(observation))
    np.testing.assert_array_equal(again, pooled)


def test_a_pooled_image_of_no_square_grid_is_refused():
    with pytest.raises(ValueError, match="20 pooled values are no square grid"):
        ray_blocks(20)


@pytest.mark.parametrize("observation, blocks", [("depth", 16), ("depth_heading_fine", 36)])
def test_checkpoint_starts_read_the_depth_a_cast_gives(observation, blocks):
    env = make_env(ENV_ID, track=TRACK, checkpoint_reset_probability=1.0, observation=observation)
    states = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 6))
    assert np.asarray(states.info["from_checkpoint"]).all()
    assert states.checkpoint_depths_m.shape[-1] == blocks
    qpos = np.asarray(states.physics.qpos)[:, env.physics_index.qpos_slice]
    cast = jax.jit(jax.vmap(env.cast_depths))(jnp.asarray(qpos[:, 0:3]),
                                              jnp.asarray(qpos[:, 3:7]))
    expected = np.asarray(env.pooled_depths(cast))  # (6, blocks)
    assert expected.shape == (6, blocks)
    np.testing.assert_allclose(np.asarray(states.obs)[:, 18:18 + blocks], expected, atol=1e-5)
    assert len({tuple(np.round(q, 3)) for q in qpos[:, 0:3]}) > 1  # several checkpoints drawn


def test_track_start_depth_equals_a_cast():
    env = make_env(ENV_ID, track=TRACK, checkpoint_reset_probability=0.0)
    state = jax.jit(env.reset)(jax.random.PRNGKey(1))
    bank = env.world.bank
    yaw = float(bank.start_yaw_rad[0])
    quaternion = jnp.asarray([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    cast = jax.jit(env.cast_depths)(jnp.asarray(bank.start_position_m[0]), quaternion)
    np.testing.assert_allclose(np.asarray(state.obs)[18:34],
                               np.asarray(env.pooled_depths(cast)), atol=1e-5)
    assert float(np.min(state.obs[18:34])) < env.config.depth_max_range_m  # something in view


def test_depth_store_is_written_where_the_state_store_is():
    rng = np.random.default_rng(0)
    n, tracks, checkpoints = 5, 2, 4
    track_id = jnp.asarray([0, 1, 1, 0, 1], jnp.int32)
    passed = jnp.asarray([2, -1, 3, 0, 1], jnp.int32)
    store_uniform = jnp.asarray([0.05, 0.01, 0.5, 0.02, 0.09])
    allowed = jnp.asarray([True, True, True, False, True])
    lead = (n, tracks, checkpoints)
    store = CheckpointStore(*(jnp.zeros(lead + (k,)) for k in (3, 4, 3, 3, 4)),
                            next_waypoint=jnp.zeros(lead, jnp.int32))
    state = [jnp.asarray(rng.random((n, k)) + 1.0) for k in (3, 4, 3, 3, 4)]
    written_state = record_checkpoints(store, track_id, passed, store_uniform, 0.1, allowed,
                                       *state, jnp.ones(n, jnp.int32), jnp)
    pooled = jnp.asarray(rng.random((n, 16)) + 1.0)
    depths = record_checkpoint_depths(jnp.zeros(lead + (16,)), track_id, passed, store_uniform,
                                      0.1, allowed, pooled)
    np.testing.assert_array_equal(np.asarray(depths[..., 0] > 0),
                                  np.asarray(written_state.position_m[..., 0] > 0))
    assert np.asarray(depths[..., 0] > 0).sum() == 2  # envs 0 and 4 (2: p, 3: crashed, 1: none)
    np.testing.assert_array_equal(depths[4, 1, 1], pooled[4])


def test_start_names_the_checkpoint_whose_state_it_restores():
    bank = bank_as(build_track_bank([load_track(TRACK)]), jnp)
    count = int(bank.checkpoint_count[0])
    n = 7
    uniform = jnp.asarray([0.0, 0.1, 0.33, 0.5, 0.77, 0.999, 0.9999999])
    lead = (n, 1, bank.max_checkpoints)
    # a store whose stored x position is the checkpoint index: the start tells the pick
    marked = jnp.zeros(lead + (3,)).at[..., 0].set(jnp.arange(bank.max_checkpoints))
    store = CheckpointStore(marked, jnp.zeros(lead + (4,)), jnp.zeros(lead + (3,)),
                            jnp.zeros(lead + (3,)), jnp.zeros(lead + (4,)),
                            jnp.zeros(lead, jnp.int32))
    uniforms = ResetUniforms(jnp.zeros(n), jnp.zeros(n), uniform, jnp.zeros((n, 3)))
    start = sample_episode_starts(bank, store, uniforms, jnp.ones(1, bool), 1.0, 0.0,
                                  jnp.zeros(3), jnp.zeros(3), jnp)
    index = start.checkpoint
    np.testing.assert_array_equal(index, start.position_m[:, 0].astype(jnp.int32))
    assert index.tolist()[0] == 0 and index.tolist()[-1] == count - 1


def test_focused_starts_restore_the_failing_checkpoint_on_both_backends():
    # Failure-focused starts (checkpoint_failure_focus): with every start a checkpoint start and
    # all of them focused, a store whose only failure score is at checkpoint 5 starts every
    # episode there, on the CPU backend and on MJX, and MJX looks up that checkpoint's depth.
    from mjquad.backends.mujoco_cpu import make_vector_env

    overrides = dict(checkpoint_reset_probability=1.0, checkpoint_failure_focus=1.0)
    env = make_env(ENV_ID, track=TRACK, **overrides)
    state = env.reset(jax.random.PRNGKey(0))
    bank = env._context.bank
    k = 5
    hover_at_k = np.asarray(bank.checkpoint_position_m[0, k])
    assert state.checkpoints.failure_score.shape == (1, 1, bank.max_checkpoints)
    store = state.checkpoints._replace(
        failure_score=state.checkpoints.failure_score.at[0, 0, k].set(1.0))
    marked = jnp.linspace(1.0, 2.5, 16)
    depths = state.checkpoint_depths_m.at[0, 0, k].set(marked)
    for seed in range(4):
        data, _, _, _, obs, from_checkpoint = env._start_episode(
            jax.random.PRNGKey(seed), store, depths, jnp.float32(0.0), env._enabled_tracks)
        assert bool(from_checkpoint)
        np.testing.assert_allclose(np.asarray(data.qpos[:3]), hover_at_k, atol=1e-6)
        np.testing.assert_allclose(np.asarray(obs[18:34]), np.asarray(marked), atol=1e-6)

    cpu = make_vector_env(ENV_ID, 4, track=TRACK, nthread=1, **overrides)
    runner = cpu.runner
    runner.checkpoints.failure_score[:, 0, k] = 1.0
    runner.reset(np.arange(4))
    np.testing.assert_allclose(runner.physics.read().position_m, np.tile(hover_at_k, (4, 1)),
                               atol=1e-12)
    cpu.close()
