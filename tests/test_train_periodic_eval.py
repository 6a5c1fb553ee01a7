"""Evaluation flights during training: per-step telemetry CSV, trajectory figure, eval/* scalars,
and `mjquad train --eval-every` writing them for SB3 PPO on the forest task."""

import csv
import json

import numpy as np
import pytest
import yaml
from PIL import Image

from mjquad.baselines import hover_action
from mjquad.policy import Policy
from mjquad.quad.params import load_platform
from mjquad.task.observation import OBSERVATION_SIZES
from mjquad.task.config import ObservationVariant
from mjquad.task.reward import REWARD_TERMS
from mjquad_train.cli import main as train_main
from mjquad_train.logging import RunLogger
from mjquad_train.periodic_eval import PeriodicEvaluator, evaluation_track

DEPTH_OBS_SIZE = OBSERVATION_SIZES[ObservationVariant.DEPTH]
FALL_ACTION = [-1.0, 0.0, 0.0, 0.0]  # zero collective thrust, zero body rates


def constant_policy(action) -> Policy:
    """A zero-weight policy: its output is the bias, whatever it observes."""
    return Policy(layers=[(np.zeros((DEPTH_OBS_SIZE, 4)), np.asarray(action, dtype=np.float32))],
                  activation="relu", log_std=np.zeros(4), obs_mean=np.zeros(DEPTH_OBS_SIZE),
                  obs_var=np.ones(DEPTH_OBS_SIZE))


def read_csv(path):
    with open(path, newline="") as handle:
        rows = list(csv.DictReader(handle))
    return rows


@pytest.fixture(scope="module")
def hover_run(tmp_path_factory):
    """The final flight of a hover policy (2000 steps: the 20 s time limit), logged to a run."""
    run_dir = tmp_path_factory.mktemp("run")
    logger = RunLogger(run_dir, tensorboard=False)
    evaluator = PeriodicEvaluator(run_dir, "MjQuad-Forest-v0", every_steps=100, final_steps=100,
                                  logger=logger, background=False)
    episodes = evaluator.finish(100, constant_policy(hover_action(load_platform())))
    logger.close()
    return run_dir, episodes


def test_schedule_folders_and_log(tmp_path):
    """Flights every 100 steps (on a worker thread) and the final one; a falling policy keeps them short."""
    logger = RunLogger(tmp_path, tensorboard=False)
    evaluator = PeriodicEvaluator(tmp_path, "MjQuad-Forest-v0", every_steps=100, final_steps=250, logger=logger)
    policy = constant_policy(FALL_ACTION)
    started = [evaluator.maybe_evaluate(steps, lambda: policy) for steps in (50, 100, 150, 200)]
    episodes = evaluator.finish(250, policy)
    logger.close()
    assert started == [False, True, False, True]
    assert [episode.env_steps for episode in episodes] == [100, 200, 250]
    assert sorted(p.name for p in (tmp_path / "eval").iterdir()) == ["step_100", "step_200", "step_250"]
    for folder in (tmp_path / "eval").iterdir():
        assert {p.name for p in folder.iterdir()} == {"telemetry.csv", "trajectory.png", "policy.npz"}
    rows = read_csv(tmp_path / "progress.csv")
    assert [int(row["env_steps"]) for row in rows] == [100, 200, 250]
    for row, episode in zip(rows, episodes):
        assert float(row["eval/return"]) == pytest.approx(episode.scalars["eval/return"])
        assert float(row["eval/success"]) == 0.0


def test_telemetry_has_one_row_per_control_step_and_terms_sum_to_reward(hover_run):
    run_dir, episodes = hover_run
    rows = read_csv(run_dir / "eval" / "step_100" / "telemetry.csv")
    # Hover never reaches a waypoint and never crashes: the 20 s time limit at 100 Hz ends it.
    assert len(rows) == 2000
    assert [int(row["step"]) for row in rows] == list(range(1, 2001))
    assert float(rows[0]["t_s"]) == pytest.approx(0.01) and float(rows[-1]["t_s"]) == pytest.approx(20.0)
    reward = np.array([float(row["reward"]) for row in rows])
    terms = np.array([[float(row[f"reward/{name}"]) for name in REWARD_TERMS] for row in rows])
    np.testing.assert_allclose(terms.sum(axis=1), reward, rtol=1e-6, atol=1e-7)
    speed = np.array([float(row["speed_mps"]) for row in rows])
    velocity = np.array([[float(row[f"v{a}_mps"]) for a in "xyz"] for row in rows])
    np.testing.assert_allclose(speed, np.linalg.norm(velocity, axis=1), rtol=1e-6, atol=1e-12)
    assert speed.max() < 1e-3  # hover holds still
    command = np.array([[float(row[name]) for name in ("command_thrust", "command_rate_x")] for row in rows])
    np.testing.assert_allclose(command, np.broadcast_to(hover_action(load_platform())[:2], (2000, 2)), atol=1e-6)
    done = np.array([[int(row[name]) for name in ("terminated", "truncated", "done")] for row in rows])
    assert done[:-1].sum() == 0 and done[-1].tolist() == [0, 1, 1]
    scalars = episodes[0].scalars
    assert scalars["eval/return"] == pytest.approx(reward.sum(), rel=1e-6)
    assert scalars["eval/success"] == 0.0 and np.isnan(scalars["eval/flight_time_s"])
    assert scalars["eval/episode_steps"] == 2000.0


def test_figure_is_written_and_not_blank(hover_run):
    run_dir, _ = hover_run
    image = np.asarray(Image.open(run_dir / "eval" / "step_100" / "trajectory.png").convert("L"), dtype=float)
    assert image.shape[0] > 500 and image.shape[1] > 500
    assert image.std() > 10.0  # a blank or single-colour image has ~0
    assert (image < 128).mean() > 0.01  # lines, labels and obstacles are drawn


def test_scalars_go_to_the_run_log(hover_run):
    run_dir, episodes = hover_run
    row, = read_csv(run_dir / "progress.csv")
    assert int(row["env_steps"]) == 100
    assert float(row["eval/return"]) == pytest.approx(episodes[0].scalars["eval/return"])
    assert float(row["eval/episode_steps"]) == 2000.0


def test_crash_terminates_the_episode_early(tmp_path):
    """Zero thrust from 1.5 m: the drone falls and the episode ends by termination, not the time limit."""
    evaluator = PeriodicEvaluator(tmp_path, "MjQuad-Forest-v0", every_steps=1, final_steps=1)
    episode, = evaluator.finish(1, constant_policy(FALL_ACTION))
    rows = read_csv(tmp_path / "eval" / "step_1" / "telemetry.csv")
    assert len(rows) == episode.scalars["eval/episode_steps"] < 200
    assert [rows[-1][name] for name in ("terminated", "truncated", "done")] == ["1", "0", "1"]
    assert float(rows[-1]["z_m"]) < 1.0 and float(rows[-1]["vz_mps"]) < -1.0


def test_tracks_of_env_ids():
    assert evaluation_track("MjQuad-Forest-v0") == "forest_0"
    assert evaluation_track("MjQuad-Racing-v0") == "racing_0"
    assert evaluation_track("MjQuad-ForestMulti-v0").startswith("forest_gen_")
    assert evaluation_track("PointReach-v0") is None


def test_disabled_and_trackless_evaluators_fly_nothing(tmp_path, capsys):
    policy = constant_policy(np.zeros(4))
    assert PeriodicEvaluator(tmp_path, "MjQuad-Forest-v0", 0, 10).finish(10, policy) == []
    assert PeriodicEvaluator(tmp_path, "PointReach-v0", 5, 10).finish(10, policy) == []
    assert "no evaluation flights for 'PointReach-v0'" in capsys.readouterr().err
    assert not (tmp_path / "eval").exists()
    with pytest.raises(ValueError, match="--eval-every: expected >= 0 env steps, got -1"):
        PeriodicEvaluator(tmp_path, "MjQuad-Forest-v0", -1, 10)


def test_cli_eval_every_writes_the_flights_of_an_sb3_run(tmp_path):
    status = train_main(["--trainer", "sb3", "--env", "MjQuad-Forest-v0", "--set", "n_envs=2", "--set", "n_steps=32",
                         "--set", "batch_size=32", "--set", "n_epochs=1", "--total-steps", "128",
                         "--eval-every", "64", "--eval-runs", "2", "--runs-dir", str(tmp_path), "--no-progress",
                         "--no-tensorboard"])
    assert status == 0
    run_dir, = tmp_path.iterdir()
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["run"]["eval_runs"] == 2  # a resume keeps it
    assert (run_dir / "best_policy.npz").is_file() and (run_dir / "best_policy.json").is_file()
    # The kept policy records its run like the snapshots do, so that it can ship as it is.
    best = Policy.load(run_dir / "best_policy.npz").metadata
    assert best["env_id"] == "MjQuad-Forest-v0" and best["trainer"] == "sb3_ppo"
    assert best["env_steps"] == json.loads((run_dir / "best_policy.json").read_text())["env_steps"]
    assert "--eval-runs 2" in best["command"]
    # Two rollouts of 64 steps: a flight after the first, and the final one with the trained policy.
    assert sorted(p.name for p in (run_dir / "eval").iterdir()) == ["step_128", "step_64"]
    for folder in (run_dir / "eval").iterdir():
        rows = read_csv(folder / "telemetry.csv")
        assert 1 <= len(rows) <= 2000 and rows[-1]["done"] == "1"
        assert (folder / "trajectory.png").stat().st_size > 10_000
    logged = [row for row in read_csv(run_dir / "progress.csv") if row.get("eval/return")]
    assert sorted(int(row["env_steps"]) for row in logged) == [64, 128]
    assert all(0.0 <= float(row["eval/success_rate"]) <= 1.0 for row in logged)
    # The exported policy carries the task config and the platform it was trained with.
    policy = Policy.load(run_dir / "policy.npz")
    assert policy.env_config["physics_substeps"] == 2
    assert policy.platform_params["mass_kg"] == 0.85


def test_cli_toy_env_trains_without_flights(tmp_path, capsys):
    status = train_main(["--trainer", "sb3", "--env", "PointReach-v0", "--set", "n_envs=2", "--set", "n_steps=32",
                         "--set", "batch_size=32", "--set", "n_epochs=1", "--total-steps", "128",
                         "--eval-every", "64", "--runs-dir", str(tmp_path), "--no-progress", "--no-tensorboard"])
    assert status == 0
    run_dir, = tmp_path.iterdir()
    assert (run_dir / "policy.npz").is_file() and not (run_dir / "eval").exists()
    assert "no evaluation flights for 'PointReach-v0'" in capsys.readouterr().err


@pytest.mark.slow  # compiles the MJX forest env and the PPO update: ~45 s on 2 shared cores
def test_cli_eval_every_writes_the_flights_of_a_jax_run(tmp_path):
    status = train_main(["--trainer", "jax", "--env", "MjQuad-Forest-v0", "--set", "num_envs=4", "--set", "num_steps=8",
                         "--set", "num_minibatches=2", "--set", "updates_per_chunk=1", "--set", "update_epochs=1",
                         "--set", "policy_hidden=[16]", "--set", "value_hidden=[16]", "--total-steps", "64",
                         "--eval-every", "32", "--runs-dir", str(tmp_path), "--no-progress", "--no-tensorboard"])
    assert status == 0
    run_dir, = tmp_path.iterdir()
    assert sorted(p.name for p in (run_dir / "eval").iterdir()) == ["step_32", "step_64"]
    logged = [row for row in read_csv(run_dir / "progress.csv") if row.get("eval/return")]
    assert sorted(int(row["env_steps"]) for row in logged) == [32, 64]


def test_selection_ranks_success_then_mean_flight_time():
    from mjquad_train.periodic_eval import selection_key

    def scalars(rate, mean_s):
        return {"eval/success": 1.0, "eval/flight_time_s": 1.0, "eval/success_rate": rate, "eval/mean_flight_time_s": mean_s}

    ranked = sorted([scalars(0.5, 4.0), scalars(1.0, 7.0), scalars(0.0, float("nan")), scalars(1.0, 6.5)],
                    key=selection_key, reverse=True)
    assert [(s["eval/success_rate"], s["eval/mean_flight_time_s"]) for s in ranked[:3]] == [(1.0, 6.5), (1.0, 7.0), (0.5, 4.0)]
    # One run per evaluation: its own success and flight time rank it.
    assert selection_key({"eval/success": 1.0, "eval/flight_time_s": 5.0}) == (1.0, -5.0)


def test_several_runs_per_evaluation_keep_the_best_policy(tmp_path):
    from pathlib import Path

    from mjquad.evaluation.evaluate import evaluate
    from mjquad_train.periodic_eval import SELECTION_SEED

    shipped = Path(__file__).resolve().parents[1] / "policies" / "forest_0.npz"
    flying, falling = Policy.load(shipped), constant_policy(FALL_ACTION)
    logger = RunLogger(tmp_path, tensorboard=False)
    evaluator = PeriodicEvaluator(tmp_path, "MjQuad-Forest-v0", every_steps=100, final_steps=300, logger=logger,
                                  background=False, runs=3)
    assert evaluator.maybe_evaluate(100, lambda: falling)
    first = json.loads((tmp_path / "best_policy.json").read_text())  # strict JSON: no NaN
    assert first["env_steps"] == 100 and first["scalars"]["eval/mean_flight_time_s"] is None  # the only one yet
    assert evaluator.maybe_evaluate(200, lambda: flying)
    episodes = evaluator.finish(300, falling)
    logger.close()
    reference = evaluate(shipped.as_posix(), "forest_0", runs=3, seed=SELECTION_SEED).summary
    scalars = episodes[1].scalars
    assert scalars["eval/success_rate"] == reference.success_rate == 1.0
    assert scalars["eval/mean_flight_time_s"] == pytest.approx(reference.mean_time_s)
    assert scalars["eval/best_flight_time_s"] == pytest.approx(reference.best_time_s)
    assert episodes[0].scalars["eval/success_rate"] == episodes[2].scalars["eval/success_rate"] == 0.0
    record = json.loads((tmp_path / "best_policy.json").read_text())
    assert record["env_steps"] == 200 and record["runs"] == 3 and record["seed"] == SELECTION_SEED
    best = Policy.load(tmp_path / "best_policy.npz")
    np.testing.assert_array_equal(best.layers[0][0], flying.layers[0][0])
    with pytest.raises(ValueError, match="--eval-runs: expected >= 1 runs, got 0"):
        PeriodicEvaluator(tmp_path, "MjQuad-Forest-v0", 100, 300, runs=0)
