"""The success-gated speed curriculum (mjquad_train.speed_gate, `--set speed_gate_success=F`)."""

import csv

import numpy as np
import pytest

from mjquad.policy import Policy
from mjquad_train.sb3_ppo import SB3Config
from mjquad.task.curriculum import stage_index
from mjquad_train.speed_gate import SuccessGatedCurriculum

SCHEDULE = ((0.0, 5.0), (0.2, 10.0), (0.4, 15.0))


def test_stage_index_follows_the_schedule_starts():
    assert [stage_index(SCHEDULE, p) for p in (0.0, 0.19, 0.2, 0.39, 0.4, 1.0)] == [0, 0, 1, 1, 2, 2]


def test_a_stage_waits_for_a_full_window_of_successes_at_the_current_limit():
    gate = SuccessGatedCurriculum(SCHEDULE, min_success=0.5, window_updates=2)
    # Within stage 0 the progress is the steps' own.
    assert gate.update(0.1, successes=9, episodes=10) == pytest.approx(0.1)
    # The steps reach stage 1, but the window holds 9 + 1 of 10 + 10 = 0.5: enough (>=).
    assert gate.update(0.25, successes=1, episodes=10) == pytest.approx(0.25)
    assert gate.stage == 1 and gate.speed_limit_mps == 10.0
    # At stage 1 the window starts empty: stage 2 waits though this update succeeded every time.
    assert gate.update(0.45, successes=10, episodes=10) == pytest.approx(0.2)
    assert gate.speed_limit_mps == 10.0
    # 10 + 4 of 10 + 20 = 0.47 < 0.5: held at stage 1's start.
    assert gate.update(0.5, successes=4, episodes=20) == pytest.approx(0.2)
    # The window keeps the last 2 updates: 4 + 8 of 20 + 10 = 0.4, then 8 + 7 of 10 + 10 = 0.75.
    assert gate.update(0.55, successes=8, episodes=10) == pytest.approx(0.2)
    assert gate.update(0.6, successes=7, episodes=10) == pytest.approx(0.6)
    assert gate.stage == 2 and gate.speed_limit_mps == 15.0


def test_the_gate_never_moves_a_stage_earlier_than_the_steps():
    gate = SuccessGatedCurriculum(SCHEDULE, min_success=0.3, window_updates=1)
    assert [gate.update(p, 10, 10) for p in (0.05, 0.1, 0.15)] == pytest.approx([0.05, 0.1, 0.15])
    assert gate.stage == 0


def test_one_stage_at_a_time_even_where_the_steps_skip_two():
    gate = SuccessGatedCurriculum(SCHEDULE, min_success=0.3, window_updates=1)
    assert gate.update(0.5, 10, 10) == pytest.approx(0.2)  # stage 1 now, stage 2 earned at 10 m/s
    assert gate.update(0.6, 10, 10) == pytest.approx(0.6)
    assert gate.stage == 2


def test_an_update_without_finished_episodes_counts_as_no_success():
    gate = SuccessGatedCurriculum(SCHEDULE, min_success=0.5, window_updates=2)
    gate.update(0.25, 0, 0)
    assert gate.window_success() is None
    gate.update(0.3, 0, 0)
    assert gate.window_success() == 0.0 and gate.stage == 0


def test_a_fallback_steps_back_once_and_caps_the_run_at_the_stage_below():
    gate = SuccessGatedCurriculum(SCHEDULE, min_success=0.5, window_updates=2, fallback_success=0.25)
    gate.update(0.1, 8, 10)
    assert gate.update(0.25, 6, 10) == pytest.approx(0.25) and gate.stage == 1  # 14 / 20 = 0.7
    assert gate.update(0.3, 2, 10) == pytest.approx(0.3)  # window not full yet: still at stage 1
    # At stage 1: 2 + 2 of 10 + 10 = 0.2 < 0.25, so back to stage 0 and its start.
    assert gate.update(0.35, 2, 10) == pytest.approx(0.0)
    assert gate.stage == 0 and gate.top_stage == 0 and gate.speed_limit_mps == 5.0
    # Stage 0 is now the top: a full window of successes does not raise the limit again.
    assert [gate.update(p, 10, 10) for p in (0.4, 0.45, 0.5)] == pytest.approx([0.0, 0.0, 0.0])
    assert gate.stage == 0


def test_a_fallback_needs_a_full_window_below_its_threshold():
    gate = SuccessGatedCurriculum(SCHEDULE, min_success=0.3, window_updates=2, fallback_success=0.2)
    gate.update(0.25, 10, 10)
    gate.update(0.3, 10, 10)
    assert gate.stage == 1  # 20 / 20
    gate.update(0.35, 0, 10)  # one update at 0 %: the window is not full
    gate.update(0.4, 5, 10)  # 0 + 5 of 20 = 0.25 >= 0.2: kept; stage 2 waits (0.25 < 0.3)
    assert gate.stage == 1 and gate.top_stage == 2


def test_a_resumed_run_rebuilds_the_gate_from_its_progress_log(tmp_path):
    total = 1000
    rows = [(100, 10, 0.8), (200, 10, 0.5), (300, 20, 0.25), (400, 0, None), (500, 10, 0.9), (600, 10, 1.0)]
    live = SuccessGatedCurriculum(SCHEDULE, 0.5, 2)
    with open(tmp_path / "progress.csv", "w", newline="") as log:
        writer = csv.writer(log)
        writer.writerow(["env_steps", "episode/count", "episode/success"])
        for steps, count, success in rows:
            writer.writerow([steps, count, "" if success is None else success])
    expected = [live.update_from_scalars(steps, total, {"episode/count": count, "episode/success": success})
                for steps, count, success in rows]
    assert expected == pytest.approx([0.1, 0.2, 0.3, 0.2, 0.5, 0.6])  # held at stage 1 at 400 steps
    replayed = SuccessGatedCurriculum(SCHEDULE, 0.5, 2)
    assert replayed.replay_progress_csv(tmp_path / "progress.csv", total, until_steps=400) == pytest.approx(0.2)
    assert replayed.stage == 1 and replayed.window_success() == pytest.approx(5 / 20)
    assert replayed.update_from_scalars(500, total, {"episode/count": 10, "episode/success": 0.9}) == pytest.approx(0.5)


def test_bad_gate_settings_are_named():
    with pytest.raises(ValueError, match=r"SB3Config field 'speed_gate_success' = 1\.5 must be in \[0, 1\]"):
        SB3Config(speed_gate_success=1.5)
    with pytest.raises(ValueError, match="SB3Config field 'speed_gate_window' = 0 must be at least 1"):
        SB3Config(speed_gate_window=0)
    with pytest.raises(ValueError, match=r"SB3Config field 'speed_gate_fallback' = 0\.4 must be in "
                                         r"\(0, speed_gate_success = 0\.3\)"):
        SB3Config(speed_gate_success=0.3, speed_gate_fallback=0.4)
    with pytest.raises(ValueError, match=r"'speed_gate_fallback' = 0\.1 must be in \(0, speed_gate_success = 0\.0\)"):
        SB3Config(speed_gate_fallback=0.1)  # a fallback without the gate
    from mjquad_train.cli import _speed_gate

    with pytest.raises(ValueError, match="'speed_gate_success' = 0.3: this env has no speed curriculum to gate"):
        _speed_gate(SB3Config(speed_gate_success=0.3), {}, follows_progress=False)


def _train(tmp_path, *extra):
    from mjquad_train.cli import main

    return main(["--trainer", "sb3", "--env", "MjQuad-Forest-v1", "--tracks", "forest_1", "--set", "n_envs=2",
                 "--set", "n_steps=8", "--set", "batch_size=8", "--set", "n_epochs=1", "--set", "policy_hidden=[8]",
                 "--set", "value_hidden=[8]", "--eval-every", "0", "--no-tensorboard", "--no-progress",
                 "--runs-dir", str(tmp_path), *extra])


def test_sb3_training_holds_the_limit_while_episodes_fail_and_resumes_held(tmp_path):
    """An untrained policy does not finish forest_1, so the gated run stays at 5 m/s where the
    -v1 schedule (10 m/s from 20 % of the steps) would have moved on; the log, the snapshot and
    the final policy say so, and a resume continues held."""
    gate = ["--set", "speed_gate_success=0.3", "--set", "speed_gate_window=1"]
    assert _train(tmp_path, *gate, "--total-steps", "64", "--export-every", "48") == 0
    (run_dir,) = tmp_path.iterdir()
    with open(run_dir / "progress.csv", newline="") as log:
        rows = list(csv.DictReader(log))
    assert [int(row["env_steps"]) for row in rows] == [16, 32, 48, 64]
    assert all(float(row.get("episode/success") or 0) == 0 for row in rows)
    assert [float(row["curriculum/speed_limit_mps"]) for row in rows] == [5.0] * 4
    assert [float(row["curriculum/progress"]) for row in rows] == [0.0] * 4
    snapshot = Policy.load(run_dir / "policies" / "step_48.npz")
    assert snapshot.env_config["training_progress"] == 0.0  # ungated: 48 / 64 = 0.75, 20 m/s
    assert Policy.load(run_dir / "policy.npz").env_config["training_progress"] == 0.0

    assert _train(tmp_path, *gate, "--total-steps", "96", "--resume", str(run_dir)) == 0
    with open(run_dir / "progress.csv", newline="") as log:
        rows = list(csv.DictReader(log))
    assert [int(row["env_steps"]) for row in rows] == [16, 32, 48, 64, 80, 96]
    assert [float(row["curriculum/speed_limit_mps"]) for row in rows] == [5.0] * 6
    assert Policy.load(run_dir / "policy.npz").env_config["training_progress"] == 0.0


def test_the_checkpoint_keeps_the_gate_so_a_resume_with_more_steps_does_not_rebuild_another(tmp_path, capsys):
    """The steps' own progress of each logged update depends on the total of its time: replayed
    against a longer total, a log can give a lower stage than the run had (forest_3 resumed from
    9M to 10.5M steps replayed to 5 m/s where it had trained at 10). So the checkpoint stores the
    gate, and a checkpoint without it is replayed, with a note saying so."""
    import json

    gate = ["--set", "speed_gate_success=0.3", "--set", "speed_gate_window=2"]
    assert _train(tmp_path, *gate, "--total-steps", "64") == 0
    (run_dir,) = tmp_path.iterdir()
    saved = run_dir / "checkpoints" / "sb3_000000000064" / "speed_gate.json"
    state = json.loads(saved.read_text())
    # Four updates of 16 steps, none finishing forest_1: stage 0, a full window of the last two.
    assert state == {"stage": 0, "top_stage": 3, "recorded": 4, "successes": [0.0, 0.0],
                     "episodes": state["episodes"]}
    # As if the run had earned 10 m/s (stage 1) by then: the resume goes on from there.
    saved.write_text(json.dumps({**state, "stage": 1, "recorded": 0, "episodes": [0.0, 0.0]}))
    assert _train(tmp_path, *gate, "--total-steps", "96", "--resume", str(run_dir)) == 0
    with open(run_dir / "progress.csv", newline="") as log:
        limits = [float(row["curriculum/speed_limit_mps"]) for row in csv.DictReader(log)]
    assert limits == [5.0] * 4 + [10.0] * 2
    assert "speed gate" not in capsys.readouterr().err
    # Without the file (a checkpoint from before it existed) the log is replayed: 5 m/s.
    (run_dir / "checkpoints" / "sb3_000000000096" / "speed_gate.json").unlink()
    assert _train(tmp_path, *gate, "--total-steps", "112", "--resume", str(run_dir)) == 0
    with open(run_dir / "progress.csv", newline="") as log:
        limits = [float(row["curriculum/speed_limit_mps"]) for row in csv.DictReader(log)]
    assert limits == [5.0] * 4 + [10.0] * 2 + [5.0]
    assert ("speed_gate.json is missing (a checkpoint from before the gate was stored): rebuilding the "
            "speed gate from progress.csv against --total-steps 112") in capsys.readouterr().err


def test_a_damaged_gate_file_is_named_with_its_field(tmp_path):
    gate = SuccessGatedCurriculum(SCHEDULE, 0.3, 2)
    gate.update(0.1, 3, 10)
    gate.save(tmp_path / "speed_gate.json")
    restored = SuccessGatedCurriculum(SCHEDULE, 0.3, 2)
    assert restored.restore(tmp_path / "speed_gate.json", 0.1) == pytest.approx(0.1)
    assert restored.state.recorded == 1 and list(restored.state.successes) == [3.0, 0.0]
    for text, message in (("{", r"not a speed gate file \(JSONDecodeError"),
                          ('{"stage": 0}', r"not a speed gate file \(KeyError: 'top_stage'\)"),
                          ('{"stage": 5, "top_stage": 2, "recorded": 0, "successes": [0, 0], "episodes": [0, 0]}',
                           r"field 'stage' = 5 is not a stage of the 3-stage speed schedule"),
                          ('{"stage": 0, "top_stage": 2, "recorded": 0, "successes": [0], "episodes": [0, 0]}',
                           r"field 'successes' = \[0\] is not a list of speed_gate_window = 2 numbers")):
        (tmp_path / "bad.json").write_text(text)
        with pytest.raises(ValueError, match=r"bad\.json: " + message):
            restored.restore(tmp_path / "bad.json", 0.1)


def test_a_checkpoint_written_before_the_gate_existed_still_resumes(tmp_path):
    """Its config file lacks the speed_gate fields; they had their default (off) then."""
    import json

    from mjquad_train.checkpoint import CheckpointError
    from mjquad_train.sb3_ppo import load_sb3_checkpoint, make_sb3_ppo, save_sb3_checkpoint, wrap_env
    from test_train_sb3 import _config, _venv

    config = _config(total_timesteps=8 * 128, policy_hidden=(16,), value_hidden=(16,), n_epochs=1)
    model = make_sb3_ppo(wrap_env(_venv(), config), config)
    save_sb3_checkpoint(tmp_path, model, config)
    config_file = tmp_path / "sb3_config.json"
    stored = json.loads(config_file.read_text())
    config_file.write_text(json.dumps({k: v for k, v in stored.items() if not k.startswith("speed_gate")}))
    assert load_sb3_checkpoint(tmp_path, _venv(), config).num_timesteps == 0
    gated = _config(total_timesteps=8 * 128, policy_hidden=(16,), value_hidden=(16,), n_epochs=1, speed_gate_success=0.3)
    with pytest.raises(CheckpointError, match=r"field 'config\.speed_gate_success' = 0\.0 does not match this run \(0\.3\)"):
        load_sb3_checkpoint(tmp_path, _venv(), gated)


def test_a_gated_resume_without_its_progress_log_is_refused_by_name(tmp_path):
    gate = SuccessGatedCurriculum(SCHEDULE, 0.3, 8)
    with pytest.raises(FileNotFoundError, match=r"progress\.csv: the speed gate \(speed_gate_success\) of a "
                                                 r"resumed run is rebuilt from this log, which is missing"):
        gate.replay_progress_csv(tmp_path / "progress.csv", 1000, until_steps=400)


# ----- the JAX trainer's gate: the same rules inside the compiled update -----

def _jax_gated_run(**changes):
    import jax

    from mjquad_train.jax_ppo import PPOConfig, make_train
    from mjquad_train.toy_env import PointReachJax

    config = PPOConfig(**{**dict(total_timesteps=32 * 8 * 10, num_envs=32, num_steps=8, num_minibatches=2,
                                 update_epochs=1, policy_hidden=(8,), value_hidden=(8,), updates_per_chunk=4,
                                 speed_gate_success=0.3, speed_gate_window=2, speed_gate_fallback=0.1), **changes})
    train = make_train(config, PointReachJax(), speed_schedule=SCHEDULE)
    chunks = []
    state = train(jax.random.PRNGKey(0), lambda state, log: chunks.append(log))
    log = {name: np.concatenate([chunk[name] for chunk in chunks]) for name in chunks[0]}
    return train, state, log


def test_the_jax_gate_moves_as_the_numpy_gate_does_on_the_same_episodes():
    train, state, log = _jax_gated_run()
    replay = SuccessGatedCurriculum(SCHEDULE, 0.3, 2, fallback_success=0.1)
    expected = [replay.update((update + 1) / 10, successes, episodes)
                for update, (successes, episodes) in enumerate(zip(log["episode/success"], log["episode/count"]))]
    np.testing.assert_allclose(log["curriculum/progress"], expected, rtol=1e-6)
    # This seed's episodes make the gate rise to 15 m/s, then fall back to 10 m/s for good.
    assert 15.0 in log["curriculum/speed_limit_mps"] and log["curriculum/speed_limit_mps"][-1] == 10.0
    assert replay.stage == 1 and replay.top_stage == 1
    host_gate = train.shard0(state)["gate"]
    assert int(host_gate.stage) == 1 and int(host_gate.top_stage) == 1
    # What the environments get and what a policy exported now stores: stage 1's start, exactly.
    assert train.progress(state) == 0.2
    assert float(np.ravel(state.env_state.info["train_progress"])[0]) == pytest.approx(log["curriculum/progress"][-2])


def test_a_jax_checkpoint_carries_the_gate():
    import jax

    train, state, _ = _jax_gated_run()
    template = train.checkpoint_template()
    host = train.shard0(state)
    assert jax.tree.map(lambda leaf: (leaf.shape, str(leaf.dtype)), template["gate"]) == \
        jax.tree.map(lambda leaf: (leaf.shape, str(leaf.dtype)), host["gate"])
    restored = train.init(None, restored=host)
    assert train.progress(restored) == 0.2
    np.testing.assert_array_equal(train.shard0(restored)["gate"].episodes, host["gate"].episodes)


def test_bad_jax_gate_settings_are_named():
    from mjquad_train.jax_ppo import PPOConfig, make_train
    from mjquad_train.toy_env import PointReachJax

    with pytest.raises(ValueError, match=r"PPOConfig field 'speed_gate_fallback' = 0\.4 must be in "
                                         r"\(0, speed_gate_success = 0\.3\)"):
        PPOConfig(speed_gate_success=0.3, speed_gate_fallback=0.4)
    with pytest.raises(ValueError, match="PPOConfig field 'speed_gate_window' = 0 must be at least 1"):
        PPOConfig(speed_gate_window=0)
    with pytest.raises(ValueError, match="'speed_gate_success' = 0.3: this env has no speed curriculum to gate"):
        make_train(PPOConfig(speed_gate_success=0.3, num_envs=8, num_steps=8, num_minibatches=1), PointReachJax())


def test_jax_cli_population_on_mjx_exports_each_run_at_its_gated_limit(tmp_path):
    import yaml

    from mjquad_train.cli import main

    # One update of 32 steps per run: no window fills, so both runs stay at the first stage,
    # where the steps alone (progress 1.0 at the end) would have reached 20 m/s.
    assert main(["--trainer", "jax", "--env", "MjQuad-Forest-v1", "--tracks", "forest_0", "forest_1",
                 "--env-set", "observation=privileged", "--set", "num_runs=2", "--set", "num_envs=8",
                 "--set", "num_steps=4", "--set", "num_minibatches=2", "--set", "update_epochs=1",
                 "--set", "policy_hidden=[8,8]", "--set", "value_hidden=[8,8]", "--set", "updates_per_chunk=1",
                 "--set", "speed_gate_success=0.3", "--set", "speed_gate_fallback=0.2",
                 "--total-steps", "32", "--eval-every", "0", "--no-tensorboard", "--no-progress",
                 "--runs-dir", str(tmp_path)]) == 0
    (run_dir,) = tmp_path.iterdir()
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["config"]["speed_gate_fallback"] == 0.2
    (row,) = csv.DictReader(open(run_dir / "progress.csv", newline=""))
    assert float(row["forest_1/curriculum/speed_limit_mps"]) == 5.0 and float(row["curriculum/progress"]) == 0.0
    for track in ("forest_0", "forest_1"):
        policy = Policy.load(run_dir / "policies" / f"{track}.npz")
        assert policy.env_config["training_progress"] == 0.0  # ungated: 1.0, 20 m/s
