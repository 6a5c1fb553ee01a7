"""Policy file: round trip, NumPy act equals the JAX network, clear errors on bad files."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjquad.policy import FORMAT_VERSION, Policy, PolicyFormatError, normalize_obs
from mjquad_train import networks
from mjquad_train.jax_ppo import PPOConfig, policy_from_params
from mjquad_train.normalizer import RunningStats

OBS_SIZE, ACTION_SIZE = 34, 4


def _jax_policy(normalize=True):
    config = PPOConfig(total_timesteps=64, num_envs=8, num_steps=8, num_minibatches=1, normalize_obs=normalize)
    params = networks.init_actor_critic(jax.random.PRNGKey(3), OBS_SIZE, ACTION_SIZE, config.policy_hidden,
                                        config.value_hidden, -0.5)
    # A last layer of scale 0.01 would make every action ~0; enlarge it so clipping at +-1 is exercised.
    params["policy"]["layers"][-1]["weight"] = params["policy"]["layers"][-1]["weight"] * 300.0
    rng = np.random.default_rng(0)
    stats = RunningStats(jnp.asarray(rng.normal(size=OBS_SIZE), jnp.float32),
                         jnp.asarray(rng.uniform(0.1, 4.0, OBS_SIZE), jnp.float32), jnp.asarray(100.0))
    return config, params, stats


def test_round_trip_and_numpy_act_equals_jax_network(tmp_path):
    config, params, stats = _jax_policy()
    policy = policy_from_params(params, stats, config, env_config={"track": "forest/0"}, platform_params={"mass_kg": 0.75})
    path = policy.save(tmp_path / "p.npz")
    loaded = Policy.load(path)
    obs = np.random.default_rng(1).normal(scale=3.0, size=(256, OBS_SIZE)).astype(np.float32)
    obs_norm = normalize_obs(jnp.asarray(obs), stats.mean, stats.var, config.obs_epsilon, config.obs_clip, jnp)
    expected = np.clip(np.asarray(networks.policy_mean(params["policy"], obs_norm, "relu")), -1.0, 1.0)
    actions = loaded.act(obs)
    assert actions.shape == (256, ACTION_SIZE)
    np.testing.assert_allclose(actions, expected, atol=2e-5)
    assert np.mean(np.abs(actions) == 1.0) > 0.05  # the clip is part of what was compared
    np.testing.assert_allclose(loaded.act(obs[7]), expected[7], atol=2e-5)  # unbatched
    assert loaded.env_config == {"track": "forest/0"} and loaded.platform_params == {"mass_kg": 0.75}
    assert loaded.metadata["trainer"] == "jax_ppo"
    np.testing.assert_array_equal(loaded.log_std, np.full(ACTION_SIZE, -0.5, np.float32))


def test_without_normalization_the_observation_passes_unchanged(tmp_path):
    config, params, stats = _jax_policy(normalize=False)
    loaded = Policy.load(policy_from_params(params, stats, config).save(tmp_path / "p.npz"))
    obs = np.random.default_rng(2).normal(scale=30.0, size=(16, OBS_SIZE)).astype(np.float32)
    expected = np.clip(np.asarray(networks.policy_mean(params["policy"], jnp.asarray(obs), "relu")), -1, 1)
    np.testing.assert_allclose(loaded.act(obs), expected, atol=2e-5)


def _rewrite(path, **changes):
    with np.load(path) as data:
        arrays = {key: data[key] for key in data.files}
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    np.savez(path, **arrays)


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"format_version": np.array(FORMAT_VERSION + 1)}, "field 'format_version'"),
        ({"obs_mean": None}, "field 'obs_mean' is missing"),
        ({"obs_var": np.ones(OBS_SIZE + 1, np.float32)}, "field 'obs_var': expected shape (34,)"),
        ({"layer_1/weight": np.ones((255, 256), np.float32)}, "field 'layer_1/weight'"),
        ({"activation": np.array("swish")}, "field 'activation'"),
        ({"env_config": np.array("{not json")}, "field 'env_config': invalid JSON"),
    ],
)
def test_bad_fields_name_the_file_and_field(tmp_path, changes, message):
    config, params, stats = _jax_policy()
    path = policy_from_params(params, stats, config).save(tmp_path / "p.npz")
    _rewrite(path, **changes)
    with pytest.raises(PolicyFormatError) as error:
        Policy.load(path)
    assert message in str(error.value) and str(path) in str(error.value)


def test_truncated_file_and_wrong_observation_size(tmp_path):
    config, params, stats = _jax_policy()
    path = policy_from_params(params, stats, config).save(tmp_path / "p.npz")
    policy = Policy.load(path)
    with pytest.raises(ValueError, match=r"expected \(\.\.\., 34\)"):
        policy.act(np.zeros(33))
    (tmp_path / "cut.npz").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(PolicyFormatError, match="cut.npz: not a readable policy"):
        Policy.load(tmp_path / "cut.npz")
    with pytest.raises(PolicyFormatError, match="no such policy file"):
        Policy.load(tmp_path / "missing.npz")
    assert json.loads(json.dumps(policy.metadata))["trainer"] == "jax_ppo"
