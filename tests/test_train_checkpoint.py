"""Checkpoints: exact round trip, clear errors for damage and mismatch, kill-and-resume of a real run."""

import csv
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
import yaml

from mjquad_train.checkpoint import CheckpointError, CheckpointFolder, load_checkpoint, save_checkpoint
from mjquad_train.jax_ppo import PPOConfig, make_train
from mjquad_train.toy_env import PointReachJax

SMALL = dict(total_timesteps=16 * 8 * 4, num_envs=16, num_steps=8, num_minibatches=2, updates_per_chunk=2,
             policy_hidden=(16,), value_hidden=(16,))
META = {"trainer": "jax_ppo", "obs_size": 4, "action_size": 2}


def _trained(config):
    train = make_train(config, PointReachJax())
    state, _ = train.run_chunk(train.init(jax.random.PRNGKey(1)))
    return train, train.shard0(state)


def test_round_trip_restores_every_leaf_and_resumes_the_step(tmp_path):
    config = PPOConfig(**SMALL)
    train, host = _trained(config)
    path = save_checkpoint(tmp_path / "c.npz", host, vars(config), META)
    restored, meta = load_checkpoint(path, train.checkpoint_template(), vars(config), META)
    for saved, loaded in zip(jax.tree.leaves(host), jax.tree.leaves(restored)):
        np.testing.assert_array_equal(saved, loaded)
    assert meta["trainer"] == "jax_ppo"
    state = train.init(None, restored=restored)
    assert train.env_steps(state) == 2 * config.steps_per_update
    state, _ = train.run_chunk(state)
    assert train.env_steps(state) == 4 * config.steps_per_update


def test_damaged_and_mismatched_checkpoints_name_file_and_field(tmp_path):
    config = PPOConfig(**SMALL)
    train, host = _trained(config)
    path = save_checkpoint(tmp_path / "c.npz", host, vars(config), META)
    template = train.checkpoint_template()

    (tmp_path / "cut.npz").write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(CheckpointError, match=r"cut\.npz: not a readable checkpoint \.npz file: "):
        load_checkpoint(tmp_path / "cut.npz", template, vars(config), META)

    with pytest.raises(CheckpointError, match=r"field 'meta\.obs_size' = 4 does not match this run \(34\)"):
        load_checkpoint(path, template, vars(config), {**META, "obs_size": 34})

    wider = PPOConfig(**{**SMALL, "policy_hidden": (32,)})
    with pytest.raises(CheckpointError, match=r"c\.npz: field 'config\.policy_hidden' = \[16\]"):
        load_checkpoint(path, make_train(wider, PointReachJax()).checkpoint_template(), vars(wider), META)
    with pytest.raises(CheckpointError, match=r"c\.npz: field 'tree/\[.*\]' has shape \((4, )?16,?\) dtype float32, expected shape \((4, )?32,?\)"):
        load_checkpoint(path, make_train(wider, PointReachJax()).checkpoint_template(), vars(config), META)

    longer = PPOConfig(**{**SMALL, "total_timesteps": 10 * SMALL["total_timesteps"]})
    load_checkpoint(path, template, vars(longer), META, config_may_differ=("total_timesteps",))  # allowed


def test_a_checkpoint_older_than_a_config_field_reads_it_at_its_default(tmp_path):
    from mjquad_train.cli import JAX_FIELDS_ADDED_LATER

    config = PPOConfig(**SMALL)
    train, host = _trained(config)
    before_the_gate = {key: value for key, value in vars(config).items() if key not in JAX_FIELDS_ADDED_LATER}
    path = save_checkpoint(tmp_path / "old.npz", host, before_the_gate, META)
    template = train.checkpoint_template()
    load_checkpoint(path, template, vars(config), META, config_defaults=JAX_FIELDS_ADDED_LATER)
    with pytest.raises(CheckpointError, match=r"old\.npz: field 'config\.speed_gate_fallback' = None does not match"):
        load_checkpoint(path, template, vars(config), META)  # without the defaults, a missing field
    window = PPOConfig(**SMALL, speed_gate_window=4)
    with pytest.raises(CheckpointError, match=r"field 'config\.speed_gate_window' = 8 does not match this run \(4\)"):
        load_checkpoint(path, template, vars(window), META, config_defaults=JAX_FIELDS_ADDED_LATER)


def test_folder_keeps_the_newest(tmp_path):
    folder = CheckpointFolder(tmp_path, keep=2)
    for step in (5, 10, 15):
        folder.save(step, {"x": np.full(3, step)}, {}, {})
    assert [p.name for p in folder.all()] == ["ckpt_0000000010.npz", "ckpt_0000000015.npz"]
    assert folder.latest().name == "ckpt_0000000015.npz"
    assert not list(tmp_path.glob("*.tmp"))


def _train_command(runs_dir, *extra):
    return [sys.executable, "-m", "mjquad_train.cli", "--runs-dir", str(runs_dir), "--no-progress", "--no-tensorboard",
            "--checkpoint-every", "1", *extra]


@pytest.mark.slow  # two training subprocesses and a third refused one: ~30-60 s on 2 shared cores
def test_killed_run_resumes_from_its_checkpoint_and_the_step_count_continues(tmp_path):
    updates = 400  # far more than run before the kill
    sets = ["--set", "num_envs=16", "--set", "num_steps=8", "--set", "num_minibatches=2", "--set", "updates_per_chunk=1",
            "--set", "policy_hidden=[16]", "--set", "value_hidden=[16]"]
    process = subprocess.Popen(_train_command(tmp_path, "--total-steps", str(16 * 8 * updates), *sets),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        checkpoints = []
        while time.monotonic() < deadline and len(checkpoints) < 3:
            time.sleep(0.2)
            checkpoints = sorted(tmp_path.glob("*/checkpoints/ckpt_*.npz"))
            assert process.poll() is None, process.stderr.read().decode()[-2000:]
        assert len(checkpoints) >= 3, "no checkpoints within 120 s"
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()
    run_dir = checkpoints[0].parents[1]
    killed_at = max(int(p.stem.split("_")[1]) for p in (run_dir / "checkpoints").glob("ckpt_*.npz"))
    assert killed_at < updates
    total_updates = killed_at + 3
    result = subprocess.run(_train_command(tmp_path, "--resume", str(run_dir), "--total-steps", str(16 * 8 * total_updates)),
                            capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    assert (run_dir / "checkpoints" / f"ckpt_{total_updates:010d}.npz").exists()
    with open(run_dir / "progress.csv", newline="") as table:
        steps = [int(row["env_steps"]) for row in csv.DictReader(table)]
    resumed = steps[steps.index(killed_at * 128) + 1:] if killed_at * 128 in steps else steps[-3:]
    assert resumed[-3:] == [128 * (killed_at + i) for i in (1, 2, 3)]
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["config"]["num_envs"] == 16 and saved["config"]["total_timesteps"] == 128 * total_updates
    from mjquad.policy import Policy

    assert Policy.load(run_dir / "policy.npz").metadata["env_steps"] == 128 * total_updates
    # The rest of the run folder is intact: refusing a mismatched resume changes nothing.
    refused = subprocess.run(_train_command(tmp_path, "--resume", str(run_dir), "--set", "num_envs=32"),
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2 and "field 'config.num_envs' = 16" in refused.stderr
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["config"]["num_envs"] == 16
