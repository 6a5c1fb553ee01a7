"""JAX PPO: learns the point-reach task on a tiny budget; data-parallel shards give the same numbers."""

import dataclasses
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np

from mjquad_train.jax_ppo import PPOConfig, make_train
from mjquad_train.toy_env import PointReachGym, PointReachJax


def mean_return(policy, episodes=40, seed=0):
    """Deterministic return of a NumPy policy on the Gymnasium twin of the training env."""
    env = PointReachGym()
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
            total += reward
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def test_jax_ppo_learns_point_reach():
    # Table 5.2 networks; 30 updates of 2,048 steps (~61k env steps) take ~20 s on 2 CPU cores.
    config = PPOConfig(total_timesteps=64 * 32 * 30, num_envs=64, num_steps=32, num_minibatches=4,
                       updates_per_chunk=10, learning_rate_start=1e-3, learning_rate_end=3e-4)
    train = make_train(config, PointReachJax())
    state = train.init(jax.random.PRNGKey(0))
    before = mean_return(train.export_policy(state))
    logs = []
    state = train(None, lambda s, log: logs.append(log), state)
    after = mean_return(train.export_policy(state))
    assert train.env_steps(state) == config.total_timesteps
    # An untrained policy (mean action ~0) stays put: return ~0. Reaching the goal from a random start
    # earns the distance covered / 0.1 m plus 1; the best possible mean is about 10.
    assert abs(before) < 1.0
    assert after > before + 7.0, (before, after)
    success = logs[-1]["episode/success"].sum() / logs[-1]["episode/count"].sum()
    assert success > 0.9
    assert np.isfinite(logs[-1]["loss/value"]).all()


DATA_PARALLEL_SCRIPT = textwrap.dedent(
    """
    import jax, numpy as np
    from mjquad_train.jax_ppo import PPOConfig, make_train
    from mjquad_train.toy_env import PointReachJax
    assert len(jax.devices()) == 2, jax.devices()
    config = PPOConfig(total_timesteps=32 * 8 * 3, num_envs=32, num_steps=8, num_minibatches=4, update_epochs=2,
                       num_shards=2, updates_per_chunk=3, policy_hidden=(32, 32), value_hidden=(32, 32))
    results = []
    for devices in (None, jax.devices()):  # two shards on one device (vmap), then one shard per device
        train = make_train(config, PointReachJax(), devices)
        state = train(jax.random.PRNGKey(7))
        host = train.shard0(state)
        leaves = jax.tree.leaves((host["params"], host["obs_stats"]))
        results.append(np.concatenate([np.ravel(leaf) for leaf in leaves]))
    fresh = make_train(config, PointReachJax())
    start = np.concatenate([np.ravel(leaf) for leaf in jax.tree.leaves(fresh.shard0(fresh.init(jax.random.PRNGKey(7)))["params"])])
    print("max_diff", float(np.abs(results[0] - results[1]).max()))
    print("moved", float(np.abs(results[0][: start.size] - start).max()))
    """
)


def test_two_devices_give_the_same_parameters_as_one_device_with_the_same_global_batch():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    result = subprocess.run([sys.executable, "-c", DATA_PARALLEL_SCRIPT], env=env, capture_output=True, text=True,
                            timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    values = dict(line.split() for line in result.stdout.splitlines() if line.startswith(("max_diff", "moved")))
    assert float(values["moved"]) > 1e-3  # three updates changed the parameters...
    assert float(values["max_diff"]) < 1e-5  # ...identically with shard_map over 2 devices and vmap on 1


def test_a_shorter_last_chunk_reuses_the_compiled_chunk_and_gives_the_same_numbers():
    small = dict(total_timesteps=16 * 8 * 5, num_envs=16, num_steps=8, num_minibatches=2, update_epochs=1,
                 policy_hidden=(8, 8), value_hidden=(8, 8))
    results = {}
    for chunk in (3, 1):  # 5 updates as 3 + 2 (the 2 in a 3-slot chunk), and as 5 single updates
        train = make_train(PPOConfig(updates_per_chunk=chunk, **small), PointReachJax())
        state = train(jax.random.PRNGKey(0))
        assert train.env_steps(state) == small["total_timesteps"]
        assert list(train._chunks) == [chunk]  # one compiled chunk per run
        policy = train.export_policy(state)
        results[chunk] = np.concatenate([np.ravel(array) for layer in policy.layers for array in layer])
    np.testing.assert_array_equal(results[3], results[1])


def test_policy_std_floor_holds_the_log_std_at_its_floor_and_is_validated():
    import math

    import pytest

    config = PPOConfig(total_timesteps=32 * 8 * 2, num_envs=32, num_steps=8, num_minibatches=4,
                       update_epochs=2, updates_per_chunk=2, policy_hidden=(16,), value_hidden=(16,),
                       init_log_std=-3.0, policy_std_min=0.2)
    train = make_train(config, PointReachJax())
    state = train(jax.random.PRNGKey(0))
    log_std = np.asarray(train.shard0(state)["params"]["policy"]["log_std"])
    # Projected up from -3 at the first step; gradient steps may move it above the floor since.
    assert (log_std >= np.float32(math.log(0.2))).all() and (log_std < math.log(0.2) + 0.01).all(), log_std
    unfloored = make_train(PPOConfig(**{**config.__dict__, "policy_std_min": 0.0}), PointReachJax())
    free = np.asarray(unfloored.shard0(unfloored(jax.random.PRNGKey(0)))["params"]["policy"]["log_std"])
    assert (free < -2.9).all()  # without the floor it stays near its start, far below log(0.2)
    with pytest.raises(ValueError, match="PPOConfig field 'policy_std_min' = 1.5 must be in \\[0, 1\\)"):
        PPOConfig(policy_std_min=1.5)


def test_episode_mean_speed_is_the_mean_of_the_per_step_speed():
    from types import SimpleNamespace

    import jax.numpy as jnp

    from mjquad_train.jax_ppo import EpisodeTracker, JaxPPO

    zeros = jnp.zeros(2)
    episodes = EpisodeTracker(zeros, zeros, {}, zeros)
    log_sums = JaxPPO._empty_log_sums({"speed_mps": 0.0}, {})
    # Env 0 flies 2, 4 and 9 m/s and ends at the third step; env 1 flies 1 m/s throughout.
    for speeds, done in (([2.0, 1.0], [0.0, 0.0]), ([4.0, 1.0], [0.0, 0.0]), ([9.0, 1.0], [1.0, 0.0])):
        state = SimpleNamespace(reward=zeros, metrics={"speed_mps": jnp.asarray(speeds)})
        episodes, log_sums = JaxPPO._track_episodes(episodes, log_sums, state, jnp.asarray(done))
    assert float(log_sums["episode/count"]) == 1.0
    assert float(log_sums["episode/mean_speed_mps"]) == 5.0  # (2 + 4 + 9) / 3
    assert float(log_sums["episode/speed_mps"]) == 9.0  # the last step's value, as before
    np.testing.assert_allclose(np.asarray(episodes.speed_sum), [0.0, 3.0])


def test_track_start_success_counts_only_the_episodes_that_started_at_the_track_start():
    from types import SimpleNamespace

    import jax.numpy as jnp

    from mjquad_train.jax_ppo import EpisodeTracker, JaxPPO
    from mjquad_train.logging import chunk_scalars

    zeros = jnp.zeros(4)
    episodes = EpisodeTracker(zeros, zeros, {}, zeros)
    log_sums = JaxPPO._empty_log_sums({"success": 0.0}, {"from_checkpoint": 0.0})
    # Four envs end an episode each: envs 0 and 1 started from a checkpoint and succeed; env 2
    # started at the track's start and succeeds, env 3 started there and fails. Then env 2 ends a
    # second, failed episode that started from a checkpoint.
    steps = (([1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0], [1.0, 1.0, 0.0, 0.0]),
             ([0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]))
    for success, done, from_checkpoint in steps:
        state = SimpleNamespace(reward=zeros, metrics={"success": jnp.asarray(success)})
        episodes, log_sums = JaxPPO._track_episodes(
            episodes, log_sums, state, jnp.asarray(done), jnp.asarray(from_checkpoint)
        )
    scalars = chunk_scalars({name: np.asarray(value)[None] for name, value in log_sums.items()})
    assert scalars["episode/count"] == 5.0
    assert scalars["episode/success"] == 3.0 / 5.0
    assert scalars["track_start/count"] == 2.0
    assert scalars["track_start/success"] == 0.5  # env 2's first episode of envs 2 and 3
    # An env without the flag (the point-reach toy) logs no track_start/ scalars.
    assert "track_start/count" not in JaxPPO._empty_log_sums({"success": 0.0}, {})


def test_value_warmup_keeps_the_policy_for_its_updates_and_then_lets_it_learn():
    import pytest

    small = dict(num_envs=16, num_steps=8, num_minibatches=2, update_epochs=2, updates_per_chunk=1,
                 policy_hidden=(8,), value_hidden=(8,))

    def parameters(updates, warmup):
        train = make_train(PPOConfig(total_timesteps=16 * 8 * updates, value_warmup_updates=warmup, **small),
                           PointReachJax())
        state = train.init(jax.random.PRNGKey(3))
        start = train.shard0(state)["params"]
        end = train.shard0(train(None, None, state))["params"]
        flat = lambda tree: np.concatenate([np.ravel(leaf) for leaf in jax.tree.leaves(tree)])
        return (flat(start["policy"]), flat(end["policy"])), (flat(start["value"]), flat(end["value"]))

    # Two warm-up updates: the policy is bit for bit the initial one, the value network learned.
    (policy_start, policy_end), (value_start, value_end) = parameters(2, warmup=2)
    np.testing.assert_array_equal(policy_end, policy_start)
    assert np.abs(value_end - value_start).max() > 1e-4
    # The third update is past the warm-up: the policy moves.
    (policy_start, policy_end), _ = parameters(3, warmup=2)
    assert np.abs(policy_end - policy_start).max() > 1e-4
    # Without a warm-up the first update already moves it.
    (policy_start, policy_end), _ = parameters(1, warmup=0)
    assert np.abs(policy_end - policy_start).max() > 1e-4
    with pytest.raises(ValueError, match="PPOConfig field 'value_warmup_updates' = -1 must be at least 0"):
        PPOConfig(value_warmup_updates=-1)


def test_value_warmup_learning_rate_holds_for_the_warmup_steps_only():
    import pytest

    config = PPOConfig(num_envs=16, num_steps=8, num_minibatches=2, update_epochs=2, total_timesteps=16 * 8 * 10,
                       learning_rate_start=1e-4, learning_rate_end=0.0, value_warmup_updates=3,
                       value_warmup_learning_rate=5e-4, policy_hidden=(8,), value_hidden=(8,))
    rate = make_train(config, PointReachJax()).learning_rate
    # 4 gradient steps per update: steps 0-11 are the warm-up's, then the linear schedule
    # from 1e-4 at step 0 to 0 at step 40 goes on where it was: 1e-4 * (1 - 12 / 40) at step 12.
    assert float(rate(0)) == pytest.approx(5e-4) and float(rate(11)) == pytest.approx(5e-4)
    assert float(rate(12)) == pytest.approx(7e-5) and float(rate(20)) == pytest.approx(5e-5)
    plain = make_train(dataclasses.replace(config, value_warmup_learning_rate=0.0), PointReachJax()).learning_rate
    assert float(plain(0)) == pytest.approx(1e-4) and float(plain(12)) == pytest.approx(7e-5)
    with pytest.raises(ValueError, match="'value_warmup_learning_rate' = -0.001 must be a finite number"):
        PPOConfig(value_warmup_learning_rate=-1e-3)
