"""`mjquad train` options: documented --help, config file + overrides with typed, named errors."""

import argparse

import pytest

from mjquad_train.cli import ConfigError, add_arguments, resolve_config


def test_help_documents_every_option():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    for action in parser._actions:
        if action.option_strings and action.dest != "help":
            assert action.help and len(action.help) > 10, action.option_strings
    text = parser.format_help()
    for option in ("--trainer", "--config", "--set", "--resume", "--checkpoint-every", "--data-parallel"):
        assert option in text


def test_file_then_overrides_then_flags(tmp_path):
    config_file = tmp_path / "c.yaml"
    config_file.write_text("num_envs: 256\nlearning_rate_start: 1\npolicy_hidden: [64, 64]\nseed: 3\n")
    config = resolve_config("jax", config_file, ["num_envs=512", "clip_value_loss=true"], seed=9, total_steps=10**6)
    assert (config.num_envs, config.seed, config.total_timesteps, config.clip_value_loss) == (512, 9, 10**6, True)
    assert config.learning_rate_start == 1.0 and isinstance(config.learning_rate_start, float)
    assert config.policy_hidden == (64, 64)
    sb3 = resolve_config("sb3", None, ["n_steps=10", "n_envs=10", "batch_size=20"])
    assert sb3.n_steps * sb3.n_envs == 100


@pytest.mark.parametrize(
    "overrides, message",
    [
        (["num_env=3"], "unknown field 'num_env'"),
        (["num_envs=many"], "field 'num_envs' = 'many' should be of type int"),
        (["num_envs"], "expected KEY=VALUE"),
        (["num_envs=true"], "field 'num_envs' = True should be of type int"),
        (["num_minibatches=7"], "PPOConfig field 'num_minibatches' = 7"),
    ],
)
def test_bad_overrides_name_the_field(overrides, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        resolve_config("jax", None, overrides)


def test_bad_file_names_the_file(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: expected a mapping"):
        resolve_config("jax", bad, [])


def test_export_every_writes_a_policy_per_multiple_with_its_training_progress(tmp_path):
    """--export-every 64 on a 256-step run (64 env steps per update): snapshots at 64, 128, 192
    and 256 steps, each recording the fraction of training done (for the speed limit it was
    trained with) in its stored task config, and the final policy too."""
    from mjquad.evaluation.pilots import policy_training_progress
    from mjquad.policy import Policy
    from mjquad_train.cli import main

    status = main(["--trainer", "jax", "--env", "PointReach-v0", "--set", "num_envs=8", "--set", "num_steps=8",
                   "--set", "num_minibatches=2", "--set", "update_epochs=1", "--set", "policy_hidden=[8,8]",
                   "--set", "value_hidden=[8,8]", "--set", "updates_per_chunk=1", "--total-steps", "256",
                   "--export-every", "64", "--eval-every", "0", "--no-tensorboard", "--no-progress",
                   "--runs-dir", str(tmp_path)])
    assert status == 0
    (run_dir,) = tmp_path.iterdir()
    names = sorted(path.name for path in (run_dir / "policies").iterdir())
    assert names == ["step_128.npz", "step_192.npz", "step_256.npz", "step_64.npz"]
    for steps in (64, 128, 192, 256):
        policy = Policy.load(run_dir / "policies" / f"step_{steps}.npz")
        assert policy.metadata["env_steps"] == steps
        assert policy.env_config["training_progress"] == steps / 256
        assert policy_training_progress(policy) == steps / 256
    assert policy_training_progress(Policy.load(run_dir / "policy.npz")) == 1.0
    assert main(["--trainer", "jax", "--env", "PointReach-v0", "--export-every", "-1",
                 "--runs-dir", str(tmp_path / "refused")]) == 2
    assert not (tmp_path / "refused").exists()  # refused before a run folder is made


def test_default_env_is_the_forest_and_unknown_tracks_fail_before_training(capsys):
    import yaml

    from mjquad_train.cli import main

    assert main(["--show-config"]) == 0
    assert yaml.safe_load(capsys.readouterr().out)["env"] == "MjQuad-Forest-v0"
    assert main(["--show-config", "--tracks", "forest_1", "my_track"]) == 2
    error = capsys.readouterr().err
    assert error.startswith("mjquad train: track 'my_track': unknown track; available "
                            "tracks: forest_0, forest_1,")
    assert "(searched " in error


def test_sb3_snapshots_record_their_tracks_so_evaluation_warns_on_another(tmp_path):
    """A snapshot (--export-every) carries the run's --tracks like the final policy, so that
    flying it on another track warns (it did not: only policy.npz recorded them)."""
    import warnings

    from mjquad.evaluation.evaluate import OtherTrackWarning, warn_if_trained_elsewhere
    from mjquad.evaluation.pilots import load_pilot
    from mjquad_train.cli import main

    status = main(["--trainer", "sb3", "--env", "MjQuad-Forest-v1", "--tracks", "forest_1", "--set", "n_envs=2",
                   "--set", "n_steps=8", "--set", "batch_size=8", "--set", "n_epochs=1", "--set", "policy_hidden=[8]",
                   "--set", "value_hidden=[8]", "--total-steps", "32", "--export-every", "16", "--eval-every", "0",
                   "--no-tensorboard", "--no-progress", "--runs-dir", str(tmp_path)])
    assert status == 0
    (run_dir,) = tmp_path.iterdir()
    pilot = load_pilot(str(run_dir / "policies" / "step_16.npz"))
    assert pilot.policy.metadata["tracks"] == ["forest_1"] and pilot.policy.metadata["env_steps"] == 16
    with pytest.warns(OtherTrackWarning, match="trained on another track than forest_2"):
        warn_if_trained_elsewhere(pilot, "forest_2")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_trained_elsewhere(pilot, "forest_1")
