"""SB3 PPO: Table 5.2 networks learn the point-reach task; export equals the torch policy; checkpoints resume."""

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from mjquad.policy import Policy
from mjquad_train.checkpoint import CheckpointError
from mjquad_train.sb3_ppo import (
    SB3Config, export_sb3_policy, load_sb3_checkpoint, make_sb3_ppo, save_sb3_checkpoint, train_sb3, wrap_env,
)
from mjquad_train.toy_env import PointReachGym
from test_train_jax_ppo import mean_return

N_ENVS = 8


def _venv(seed=0):
    venv = DummyVecEnv([PointReachGym for _ in range(N_ENVS)])
    venv.seed(seed)
    return venv


def _config(**changes):
    values = dict(total_timesteps=N_ENVS * 128 * 6, n_envs=N_ENVS, n_steps=128, batch_size=256, n_epochs=5,
                  learning_rate_start=1e-3, learning_rate_end=3e-4)
    return SB3Config(**{**values, **changes})


def test_defaults_are_table_5_2():
    config = SB3Config()
    assert config.n_envs * config.n_steps == 25_000 and config.n_envs == 100
    assert config.policy_hidden == (256, 256, 128) and config.value_hidden == (512, 512, 256)
    assert (config.gamma, config.learning_rate_start, config.learning_rate_end, config.activation) == (0.99, 5e-4, 3e-5, "relu")


def test_sb3_ppo_learns_point_reach_and_exports_the_same_policy(tmp_path):
    config = _config()
    model = make_sb3_ppo(wrap_env(_venv(), config), config)
    before = mean_return(export_sb3_policy(model))
    updates = []
    train_sb3(model, config, on_update=lambda steps, scalars: updates.append((steps, scalars)))
    policy = Policy.load(export_sb3_policy(model, metadata={"note": "test"}).save(tmp_path / "p.npz"))
    after = mean_return(policy)
    assert abs(before) < 1.0
    assert after > before + 6.0, (before, after)
    assert [steps for steps, _ in updates] == [N_ENVS * 128 * (i + 1) for i in range(6)]
    assert updates[-1][1]["episode/success"] > 0.5 and "episode/reward/progress" in updates[-1][1]
    # Update statistics under the JAX trainer's names, from the second rollout on (after an update).
    assert "loss/value" not in updates[0][1]
    for _, scalars in updates[1:]:
        assert scalars["loss/value"] > 0 and scalars["loss/entropy"] > 0 and 0 <= scalars["loss/clip_fraction"] <= 1
        assert np.isfinite([scalars["loss/policy"], scalars["loss/approx_kl"]]).all()

    # The file's NumPy policy equals SB3's own deterministic action, VecNormalize included.
    venv = model.get_env()
    obs = np.random.default_rng(0).uniform(-1.5, 1.5, (64, 4)).astype(np.float32)
    with torch.no_grad():
        reference, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(policy.act(obs), reference, atol=1e-5)
    assert not np.allclose(venv.obs_rms.var, 1.0)  # the statistics are real, not the identity
    assert policy.metadata["trainer"] == "sb3_ppo" and policy.metadata["env_steps"] == config.total_timesteps


def test_checkpoint_resumes_step_count_and_rejects_damage(tmp_path):
    config = _config(total_timesteps=N_ENVS * 128, policy_hidden=(16,), value_hidden=(16,), n_epochs=1)
    model = make_sb3_ppo(wrap_env(_venv(), config), config)
    train_sb3(model, config)
    save_sb3_checkpoint(tmp_path, model, config)
    longer = _config(total_timesteps=N_ENVS * 128 * 2, policy_hidden=(16,), value_hidden=(16,), n_epochs=1)
    resumed = load_sb3_checkpoint(tmp_path, _venv(1), longer)
    assert resumed.num_timesteps == N_ENVS * 128
    np.testing.assert_array_equal(resumed.get_env().obs_rms.mean, model.get_env().obs_rms.mean)
    train_sb3(resumed, longer)
    assert resumed.num_timesteps == N_ENVS * 128 * 2

    with pytest.raises(CheckpointError, match=r"field 'config\.n_epochs' = 1 does not match this run \(2\)"):
        load_sb3_checkpoint(tmp_path, _venv(), _config(total_timesteps=1024, policy_hidden=(16,), value_hidden=(16,), n_epochs=2))
    model_file = tmp_path / "sb3_model.zip"
    model_file.write_bytes(model_file.read_bytes()[:500])
    with pytest.raises(CheckpointError) as raised:
        load_sb3_checkpoint(tmp_path, _venv(), longer)
    assert str(raised.value) == f"{model_file}: not a readable SB3 checkpoint .zip file: not a zip archive (500 bytes)"
