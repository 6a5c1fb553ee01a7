"""`mjquad train --init-policy`: a new JAX run starts its policy network, log std and observation
normalizer from a trained policy file; mismatched files are refused with the file and field named."""

import dataclasses

import jax
import numpy as np
import pytest

from mjquad.policy import Policy
from mjquad_train.jax_ppo import PPOConfig, make_train
from mjquad_train.toy_env import PointReachJax

SMALL = PPOConfig(total_timesteps=8 * 8 * 2, num_envs=8, num_steps=8, num_minibatches=2, update_epochs=1,
                  policy_hidden=(8, 8), value_hidden=(8, 8), updates_per_chunk=1, policy_std_min=0.5)


class TwoVariantPointReach(PointReachJax):
    """PointReach with two (identical) variants, so that a population of two runs can train on it."""

    num_variants = 2

    def reset(self, rng, variant=0):
        return super().reset(rng)


def trained_policy(log_std=-2.0, env_steps=12_345) -> Policy:
    """A policy file's contents as a short run exports them, with a log std below the floor and
    non-trivial normalizer statistics, so that the test can tell them from a fresh run's."""
    train = make_train(SMALL, PointReachJax())
    policy = train.export_policy(train(jax.random.PRNGKey(3)), metadata={"env_steps": env_steps})
    return dataclasses.replace(policy, log_std=np.full(policy.action_size, log_std, np.float32),
                               obs_mean=np.array([0.5, -0.25, 1.0, 2.0], np.float32),
                               obs_var=np.array([4.0, 0.25, 1.0, 9.0], np.float32))


@pytest.mark.parametrize("num_runs", [1, 2])
def test_every_run_starts_from_the_policy_and_flies_as_it_does(num_runs):
    policy = trained_policy()
    config = dataclasses.replace(SMALL, num_runs=num_runs)
    train = make_train(config, TwoVariantPointReach())
    state = train.init(jax.random.PRNGKey(0), initial_policy=policy)
    observations = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32) * 3.0
    expected = policy.act(observations)
    for run in range(num_runs):
        started = train.export_policy(state, run=run)
        for (weight, bias), (want_weight, want_bias) in zip(started.layers, policy.layers):
            np.testing.assert_array_equal(weight, want_weight)
            np.testing.assert_array_equal(bias, want_bias)
        np.testing.assert_array_equal(started.obs_mean, [0.5, -0.25, 1.0, 2.0])
        np.testing.assert_array_equal(started.obs_var, [4.0, 0.25, 1.0, 9.0])
        np.testing.assert_allclose(started.log_std, np.log(0.5), rtol=1e-6)  # -2.0 raised to the floor
        np.testing.assert_allclose(started.act(observations), expected, rtol=1e-6, atol=1e-6)
    counts = np.ravel(train.shard0(state)["obs_stats"].count)
    np.testing.assert_array_equal(counts, [12_345.0] * num_runs)  # the policy's env steps
    fresh = make_train(config, TwoVariantPointReach()).init(jax.random.PRNGKey(0))
    assert not np.allclose(train.export_policy(fresh).act(observations), expected)  # it is not the default


def test_a_policy_of_other_networks_or_normalization_is_refused_with_its_field():
    policy = dataclasses.replace(trained_policy(), source="runs/a/policy.npz")
    wider = make_train(dataclasses.replace(SMALL, policy_hidden=(16, 8)), PointReachJax())
    with pytest.raises(ValueError, match=r"runs/a/policy.npz: field 'layer_<i>/weight': layer sizes "
                                         r"\[4, 8, 8, 2\] do not match this run's policy network \[4, 16, 8, 2\]"):
        wider.init(jax.random.PRNGKey(0), initial_policy=policy)
    tanh = make_train(dataclasses.replace(SMALL, activation="tanh"), PointReachJax())
    with pytest.raises(ValueError, match="runs/a/policy.npz: field 'activation' = 'relu': this run trains "
                                         "activation = 'tanh'"):
        tanh.init(jax.random.PRNGKey(0), initial_policy=policy)
    clipped = make_train(dataclasses.replace(SMALL, obs_clip=5.0), PointReachJax())
    with pytest.raises(ValueError, match="runs/a/policy.npz: field 'obs_clip' = 10.0: this run normalizes "
                                         "with obs_clip = 5.0"):
        clipped.init(jax.random.PRNGKey(0), initial_policy=policy)


def test_cli_records_the_initial_policy_and_refuses_what_it_cannot_do(tmp_path, capsys):
    import yaml

    from mjquad_train.cli import ConfigError, _initial_policy, main

    small = ["--trainer", "jax", "--env", "PointReach-v0", "--set", "num_envs=8", "--set", "num_steps=8",
             "--set", "num_minibatches=2", "--set", "update_epochs=1", "--set", "policy_hidden=[8,8]",
             "--set", "value_hidden=[8,8]", "--set", "updates_per_chunk=1", "--total-steps", "128",
             "--eval-every", "0", "--no-tensorboard", "--no-progress"]
    assert main(small + ["--runs-dir", str(tmp_path / "first")]) == 0
    (first,) = (tmp_path / "first").iterdir()
    start = first / "policy.npz"
    assert main(small + ["--runs-dir", str(tmp_path / "second"), "--init-policy", str(start)]) == 0
    (second,) = (tmp_path / "second").iterdir()
    assert yaml.safe_load((second / "config.yaml").read_text())["init_policy"] == str(start)
    assert Policy.load(second / "policy.npz").metadata["init_policy"] == str(start)

    assert main(small + ["--resume", str(second), "--init-policy", str(start)]) == 2
    assert "--init-policy starts a new run; --resume continues one" in capsys.readouterr().err
    assert main(["--trainer", "sb3", "--init-policy", str(start), "--runs-dir", str(tmp_path / "sb3")]) == 2
    assert "--init-policy is for --trainer jax, not 'sb3'" in capsys.readouterr().err
    assert not (tmp_path / "sb3").exists()

    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a policy")
    assert main(small + ["--runs-dir", str(tmp_path / "third"), "--init-policy", str(corrupt)]) == 2
    assert f"{corrupt}: not a readable policy .npz file" in capsys.readouterr().err
    assert not list((tmp_path / "third").glob("*"))  # no run folder left behind

    privileged = dataclasses.replace(Policy.load(start), env_config={"observation": "privileged"})
    privileged.save(tmp_path / "privileged.npz")
    with pytest.raises(ConfigError, match="privileged.npz: field 'env_config.observation' = 'privileged', "
                                          "but this env observes 'depth'"):
        _initial_policy(tmp_path / "privileged.npz", {"observation": "depth"})


def test_each_run_of_a_population_starts_from_its_own_policy():
    first = trained_policy(env_steps=1_000)
    second = dataclasses.replace(trained_policy(env_steps=2_000), obs_mean=np.array([-1.0, 0.0, 3.0, 0.5], np.float32),
                                 layers=[(weight * 2.0, bias - 1.0) for weight, bias in trained_policy().layers])
    train = make_train(dataclasses.replace(SMALL, num_runs=2), TwoVariantPointReach())
    state = train.init(jax.random.PRNGKey(0), initial_policy=[first, second])
    observations = np.random.default_rng(1).normal(size=(16, 4)).astype(np.float32) * 3.0
    for run, policy in enumerate((first, second)):
        started = train.export_policy(state, run=run)
        np.testing.assert_array_equal(started.obs_mean, policy.obs_mean)
        np.testing.assert_allclose(started.act(observations), policy.act(observations), rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(np.ravel(train.shard0(state)["obs_stats"].count), [1_000.0, 2_000.0])
    assert not np.allclose(first.act(observations), second.act(observations))  # the runs do differ
    with pytest.raises(ValueError, match="JaxPPO.init: 3 initial policies for 2 runs: give one for every run, "
                                         "or one per run"):
        train.init(jax.random.PRNGKey(0), initial_policy=[first, second, first])


def test_cli_takes_one_initial_policy_per_run_or_one_for_all(tmp_path, capsys):
    from mjquad_train.cli import _started_from_of_run, main

    assert _started_from_of_run(["a.npz", "b.npz"], 1) == "b.npz"
    assert _started_from_of_run(["a.npz"], 1) == "a.npz"  # one file for every run
    assert _started_from_of_run("old.npz", 1) == "old.npz"  # config.yaml of a run from before the lists
    assert _started_from_of_run(None, 0) is None
    policy = tmp_path / "start.npz"
    trained_policy().save(policy)
    argv = ["--trainer", "jax", "--env", "PointReach-v0", "--set", "num_runs=2", "--set", "num_envs=8",
            "--set", "num_steps=8", "--total-steps", "128", "--runs-dir", str(tmp_path / "runs"), "--init-policy", str(policy), str(policy), str(policy)]
    assert main(argv) == 2
    assert "--init-policy: 3 files for num_runs = 2: give one file for every run, or 2 (one per run, in " \
           "--tracks order)" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())
