"""Nothing lost, nothing silent: damaged files, killed writers and trainers, bad values.

Each case damages something the way a user's machine does (a truncated, bit-flipped, empty or
foreign file; kill -9 at a random moment; SIGINT; a second trainer on one folder; a value that
cannot work) and checks that nothing is lost and that the message is the exact one line.
"""

import csv
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from mjquad.cli import main as mjquad_main
from mjquad.fileio import FILE_MODE, UnreadableCacheWarning
from mjquad.scene.mjcf import SceneDescription, box, ground_plane
from mjquad.scene.registry import bake_scene_sdf, load_scene
from mjquad.sdf.grid import SDFGrid

PYTHON = sys.executable
SB3_TINY = ["--trainer", "sb3", "--env", "PointReach-v0", "--set", "n_envs=2", "--set", "n_steps=8",
            "--set", "batch_size=8", "--set", "n_epochs=1", "--set", "policy_hidden=[8]",
            "--set", "value_hidden=[8]", "--eval-every", "0", "--no-tensorboard", "--no-progress"]
JAX_TINY = ["--trainer", "jax", "--env", "PointReach-v0", "--set", "num_envs=4", "--set", "num_steps=4",
            "--set", "num_minibatches=2", "--set", "update_epochs=1", "--set", "policy_hidden=[8]",
            "--set", "value_hidden=[8]", "--set", "updates_per_chunk=1", "--eval-every", "0",
            "--no-tensorboard", "--no-progress"]


def _tiny_scene(folder: Path) -> Path:
    scene = SceneDescription(name="crate", geoms=(ground_plane(3, 3), box("crate", (0.5, 0.0, 0.5), (0.3, 0.3, 0.5), "wall")),
                             flight_bounds_lo=(-1.5, -1.5, 0.0), flight_bounds_hi=(1.5, 1.5, 1.5), sdf_resolution_m=0.1)
    path = folder / "crate.xml"
    path.write_text(scene.to_mjcf())
    return path


def _damage(path: Path, how: str) -> None:
    data = path.read_bytes()
    if how == "truncated":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    elif how == "text":
        path.write_text("this is not an SDF\n")
    elif how == "bit-flipped":  # one bit in the middle of the compressed values
        middle = len(data) // 2
        path.write_bytes(data[:middle] + bytes([data[middle] ^ 0x10]) + data[middle + 1:])


@pytest.mark.parametrize("how, reason", [
    ("truncated", "not a zip archive ({size} bytes)"),
    ("empty", "the file is empty"),
    ("text", "not a zip archive (19 bytes)"),
    ("bit-flipped", None),
])
def test_a_damaged_sdf_is_baked_again_with_a_one_line_warning(tmp_path, how, reason):
    xml = _tiny_scene(tmp_path)
    grid, rebaked = bake_scene_sdf(xml)
    sdf_path = tmp_path / "crate.sdf.npz"
    assert rebaked and oct(sdf_path.stat().st_mode & 0o777) == oct(FILE_MODE)
    _damage(sdf_path, how)
    size = sdf_path.stat().st_size
    with pytest.warns(UnreadableCacheWarning) as caught:
        scene = load_scene(xml)
    (warning,) = caught
    prefix = f"{sdf_path}: not a readable .npz SDF file: "
    message = str(warning.message)
    if reason is None:
        assert message.startswith(prefix) and message.endswith("; baking it again") and "\n" not in message
    else:
        assert message == prefix + reason.format(size=size) + "; baking it again"
    np.testing.assert_array_equal(scene.sdf.values, grid.values)
    np.testing.assert_array_equal(SDFGrid.load(sdf_path).values, grid.values)  # the file is whole again


def test_kill_9_during_forced_bakes_never_leaves_an_unreadable_sdf(tmp_path):
    """A process rebakes the scene with --force in a loop; kill -9 at random moments of it."""
    xml = _tiny_scene(tmp_path)
    grid, _ = bake_scene_sdf(xml)
    loop = ("import sys\nfrom mjquad.scene.registry import bake_scene_sdf\nprint('ready', flush=True)\n"
            f"while True:\n    bake_scene_sdf({str(xml)!r}, force=True)\n")
    rng = np.random.default_rng(19)
    for delay_s in rng.uniform(0.0, 0.3, size=3):
        process = subprocess.Popen([PYTHON, "-c", loop], stdout=subprocess.PIPE, text=True)
        assert process.stdout.readline() == "ready\n"
        time.sleep(delay_s)
        process.kill()
        process.wait()
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # the file must load as it is: no rebake
            loaded, rebaked = bake_scene_sdf(xml)
        assert not rebaked
        np.testing.assert_array_equal(loaded.values, grid.values)
    assert mjquad_main(["scene", "bake", str(xml)]) == 0


def test_forced_bake_keeps_the_old_file_until_the_new_one_is_complete(tmp_path, monkeypatch):
    xml = _tiny_scene(tmp_path)
    bake_scene_sdf(xml)
    before = (tmp_path / "crate.sdf.npz").read_bytes()

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("mjquad.scene.registry.bake", interrupted)  # our own module, not a library
    with pytest.raises(KeyboardInterrupt):
        bake_scene_sdf(xml, force=True)
    assert (tmp_path / "crate.sdf.npz").read_bytes() == before
    assert sorted(path.name for path in tmp_path.iterdir()) == ["crate.sdf.npz", "crate.xml"]


# ----- procedural-forest cache -----

def _forest_cache_file(seed: int) -> Path:
    from mjquad.scene.random_forest import cache_dir, cached_forest_variant

    cached_forest_variant(seed)
    return cache_dir() / f"{seed}.npz"


@pytest.mark.parametrize("field, value, message", [
    ("trunk_radius_m", np.zeros((3, 3)), "field 'trunk_radius_m' has shape (3, 3) (dtype float64), expected ('n',)"),
    ("waypoints", np.zeros((2, 2)), "field 'waypoints' has shape (2, 2) (dtype float64), expected ('k', 3)"),
    ("trunk_xy_m", None, "field 'trunk_xy_m' holds non-finite values"),
])
def test_an_inconsistent_forest_cache_file_is_drawn_again(field, value, message):
    from mjquad.scene.random_forest import cached_forest_variant, sample_forest_variant

    seed = 7
    path = _forest_cache_file(seed)
    with np.load(path) as stored:
        arrays = {name: stored[name] for name in stored.files}
    arrays[field] = value if value is not None else np.full_like(arrays[field], np.nan)
    np.savez(path, **arrays)
    with pytest.warns(UnreadableCacheWarning) as caught:
        variant = cached_forest_variant(seed)
    assert str(caught[0].message) == f"{path}: {message}; drawing the variant again"
    fresh = sample_forest_variant(seed)
    np.testing.assert_array_equal(variant.trunk_xy_m, fresh.trunk_xy_m)
    np.testing.assert_array_equal(cached_forest_variant(seed).trunk_radius_m, fresh.trunk_radius_m)


def test_a_mixed_world_cache_file_without_a_field_is_drawn_again_with_its_name():
    from mjquad.scene.random_mixed import cache_dir, cached_mixed_variant, sample_mixed_variant

    seed = 3
    cached_mixed_variant(seed)
    path = cache_dir() / f"{seed}.npz"
    with np.load(path) as stored:
        arrays = {name: stored[name] for name in stored.files if name != "box_half_m"}
    np.savez(path, **arrays)
    with pytest.warns(UnreadableCacheWarning) as caught:
        variant = cached_mixed_variant(seed)
    assert str(caught[0].message) == f"{path}: field 'box_half_m' is missing; drawing the variant again"
    fresh = sample_mixed_variant(seed)
    np.testing.assert_array_equal(variant.obstacles.box_half_m, fresh.obstacles.box_half_m)
    with np.load(path) as stored:  # the file is whole again
        np.testing.assert_array_equal(stored["box_half_m"], fresh.obstacles.box_half_m)


# ----- policy files -----

def test_a_text_file_named_npz_is_not_a_pickle_problem(tmp_path):
    from mjquad.policy import Policy, PolicyFormatError

    path = tmp_path / "policy.npz"
    path.write_text("hello\n")
    with pytest.raises(PolicyFormatError) as raised:
        Policy.load(path)
    assert str(raised.value) == f"{path}: not a readable policy .npz file: not a zip archive (6 bytes)"


# ----- training bookkeeping -----

def _train(tmp_path, *extra, runs_dir="runs"):
    from mjquad_train.cli import main

    return main([*extra, "--runs-dir", str(tmp_path / runs_dir)])


def _steps(run_dir: Path) -> list[int]:
    with open(run_dir / "progress.csv", newline="") as handle:
        return [int(row["env_steps"]) for row in csv.DictReader(handle)]


@pytest.mark.parametrize("total, message", [
    (10, "mjquad train: SB3Config field 'total_timesteps' = 10 is less than one update: the minimum is "
         "n_steps * n_envs = 16"),
    (0, "mjquad train: SB3Config field 'total_timesteps' = 0 is less than one update: the minimum is "
        "n_steps * n_envs = 16"),
    (-5, "mjquad train: SB3Config field 'total_timesteps' = -5 is less than one update: the minimum is "
         "n_steps * n_envs = 16"),
])
def test_a_total_below_one_update_is_refused_with_the_minimum(tmp_path, capsys, total, message):
    assert _train(tmp_path, *SB3_TINY, "--total-steps", str(total)) == 2
    assert capsys.readouterr().err == message + "\n"
    assert not (tmp_path / "runs").exists()


def test_the_jax_minimum_is_in_the_message_too(tmp_path, capsys):
    assert _train(tmp_path, *JAX_TINY, "--total-steps", "15") == 2
    assert capsys.readouterr().err == ("mjquad train: PPOConfig field 'total_timesteps' = 15 is less than one "
                                       "update: the minimum is num_envs * num_steps = 16\n")


def test_the_sb3_learning_rate_never_goes_below_its_end_value():
    from mjquad_train.sb3_ppo import linear_schedule

    schedule = linear_schedule(5e-4, 3e-5)
    # SB3's progress_remaining of the last rollout of 36 steps with 16 per update: 1 - 48/36.
    assert [schedule(p) for p in (1.0, 0.5, 0.0, 1 - 48 / 36, -359.0)] == [5e-4, 2.65e-4, 3e-5, 3e-5, 3e-5]


def test_a_total_not_a_multiple_of_one_update_ends_at_the_end_rate(tmp_path):
    """36 steps at 16 per update: three updates (48 steps), the last logged at the end rate."""
    assert _train(tmp_path, *SB3_TINY, "--total-steps", "36", "--set", "learning_rate_end=0.0001") == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    with open(run_dir / "progress.csv", newline="") as handle:
        rates = [float(row["learning_rate"]) for row in csv.DictReader(handle)]
    assert rates == pytest.approx([5e-4, 5e-4 - 4e-4 * 16 / 36, 5e-4 - 4e-4 * 32 / 36]) and min(rates) >= 1e-4


def test_resume_without_a_checkpoint_is_refused(tmp_path, capsys):
    from mjquad_train.run_folder import write_run_config

    run_dir = tmp_path / "runs" / "empty"
    write_run_config(run_dir, {"trainer": "sb3", "env": "PointReach-v0", "env_kwargs": {},
                               "config": {"n_envs": 2, "n_steps": 8, "batch_size": 8, "total_timesteps": 32}})
    assert _train(tmp_path, "--resume", str(run_dir), "--no-progress", "--no-tensorboard") == 2
    assert capsys.readouterr().err == (f"mjquad train: {run_dir}/checkpoints: no checkpoint to resume from; "
                                       "start a new run without --resume\n")
    assert not (run_dir / "progress.csv").exists()


@pytest.mark.parametrize("text, message", [
    ("trainer: [unclosed\n", "malformed YAML at line 2, column 1: expected ',' or ']', but got '<stream end>'"),
    ("- 1\n", "expected a mapping of trainer, env, config, got list"),
    ("trainer: sb3\nenv: PointReach-v0\nconfig: 3\n", "field 'config' = 3: must be a dict"),
])
def test_a_broken_config_yaml_on_resume_is_one_line(tmp_path, capsys, text, message):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.yaml").write_text(text)
    assert _train(tmp_path, "--resume", str(run_dir)) == 2
    assert capsys.readouterr().err == f"mjquad train: {run_dir / 'config.yaml'}: {message}\n"


def test_sb3_resume_falls_back_to_the_previous_checkpoint_and_keeps_the_run_settings(tmp_path, capsys):
    assert _train(tmp_path, *SB3_TINY, "--total-steps", "48", "--checkpoint-every", "16", "--export-every", "32") == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    folders = sorted(path.name for path in (run_dir / "checkpoints").iterdir())
    assert folders == ["sb3_000000000032", "sb3_000000000048"]
    newest = run_dir / "checkpoints" / "sb3_000000000048" / "sb3_model.zip"
    _damage(newest, "truncated")
    size = newest.stat().st_size
    capsys.readouterr()
    assert _train(tmp_path, "--resume", str(run_dir), "--total-steps", "80", "--no-progress", "--no-tensorboard") == 0
    err = capsys.readouterr().err
    assert err.splitlines()[:2] == [
        f"mjquad train: warning: {newest}: not a readable SB3 checkpoint .zip file: not a zip archive ({size} bytes); "
        "trying the previous checkpoint",
        f"mjquad train: resuming from the older checkpoint {run_dir / 'checkpoints' / 'sb3_000000000032'}",
    ]
    assert _steps(run_dir) == [16, 32, 48, 64, 80]  # 48 logged before the damage, once
    import yaml

    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["run"] == {"checkpoint_every": 16, "eval_every": 0, "eval_runs": 1, "export_every": 32}
    assert saved["command"] == ["mjquad", "train", *SB3_TINY, "--total-steps", "48", "--checkpoint-every", "16",
                                "--export-every", "32", "--runs-dir", str(tmp_path / "runs")]
    assert saved["resumed"] == [["mjquad", "train", "--resume", str(run_dir), "--total-steps", "80", "--no-progress",
                                 "--no-tensorboard", "--runs-dir", str(tmp_path / "runs")]]
    assert sorted(path.name for path in (run_dir / "policies").iterdir()) == ["step_32.npz", "step_64.npz"]


def test_jax_resume_falls_back_to_the_previous_checkpoint(tmp_path, capsys):
    assert _train(tmp_path, *JAX_TINY, "--total-steps", "64", "--checkpoint-every", "16") == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    checkpoints = sorted((run_dir / "checkpoints").iterdir())
    assert [path.name for path in checkpoints] == ["ckpt_0000000002.npz", "ckpt_0000000003.npz", "ckpt_0000000004.npz"]
    assert {oct(path.stat().st_mode & 0o777) for path in checkpoints + [run_dir / "policy.npz"]} == {oct(FILE_MODE)}
    _damage(checkpoints[-1], "empty")
    capsys.readouterr()
    assert _train(tmp_path, "--resume", str(run_dir), "--total-steps", "96", "--no-progress", "--no-tensorboard") == 0
    err = capsys.readouterr().err.splitlines()
    assert err[:2] == [f"mjquad train: warning: {checkpoints[-1]}: not a readable checkpoint .npz file: the file is "
                       "empty; trying the previous checkpoint",
                       f"mjquad train: resuming from the older checkpoint {checkpoints[-2]}"]
    assert _steps(run_dir) == [16, 32, 48, 64, 80, 96]


def test_a_second_trainer_on_one_folder_is_refused_and_a_stale_lock_taken_over(tmp_path, capsys):
    assert _train(tmp_path, *SB3_TINY, "--total-steps", "16") == 0
    (run_dir,) = (tmp_path / "runs").iterdir()
    holder = subprocess.Popen([PYTHON, "-c", "import time; time.sleep(60)"])
    try:
        (run_dir / "train.lock").write_text(f"{holder.pid}\n")
        capsys.readouterr()
        assert _train(tmp_path, "--resume", str(run_dir), "--total-steps", "32") == 2
        assert capsys.readouterr().err == (f"mjquad train: {run_dir / 'train.lock'}: the run folder is in use by "
                                           f"another training (process {holder.pid}); wait for it to end or stop it\n")
        assert _steps(run_dir) == [16]
    finally:
        holder.kill()
        holder.wait()
    assert _train(tmp_path, "--resume", str(run_dir), "--total-steps", "32", "--no-progress") == 0
    assert capsys.readouterr().err.splitlines()[0] == (
        f"mjquad train: {run_dir / 'train.lock'}: process {holder.pid} no longer runs; taking over its lock")
    assert _steps(run_dir) == [16, 32] and not (run_dir / "train.lock").exists()


def _kill_and_resume(tmp_path, tiny, total: int, every: int, delays_s, first_checkpoint: str):
    """Start a training, kill -9 it at each delay after its first checkpoint, resume; every step
    of progress.csv appears once, in order, and the run ends at `total`."""
    runs = tmp_path / "runs"
    command = [PYTHON, "-m", "mjquad_train.cli", *tiny, "--total-steps", str(total),
               "--checkpoint-every", str(every), "--runs-dir", str(runs)]
    run_dir = None
    for delay_s in delays_s:
        process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            found = list(runs.glob(f"*/checkpoints/{first_checkpoint}")) if run_dir is None else [run_dir]
            if found:
                run_dir = run_dir or found[0].parents[1]
                break
            time.sleep(0.05)
        time.sleep(delay_s)
        process.send_signal(signal.SIGKILL)
        assert process.wait() == -signal.SIGKILL  # killed mid-run, not finished before
        command = [PYTHON, "-m", "mjquad_train.cli", "--resume", str(run_dir), "--no-progress", "--no-tensorboard"]
    assert subprocess.run(command, capture_output=True).returncode == 0
    steps = _steps(run_dir)
    assert steps == sorted(set(steps)) and steps[-1] == total
    return run_dir, steps


def test_kill_9_of_the_sb3_trainer_at_random_moments_loses_nothing(tmp_path):
    run_dir, steps = _kill_and_resume(tmp_path, SB3_TINY, 16 * 80, 16, np.random.default_rng(5).uniform(0, 1.0, 1),
                                      "sb3_*")
    assert steps == list(range(16, 16 * 81, 16))


def test_kill_9_of_the_jax_trainer_at_random_moments_loses_nothing(tmp_path):
    run_dir, steps = _kill_and_resume(tmp_path, JAX_TINY, 16 * 80, 16, np.random.default_rng(6).uniform(0, 1.0, 1),
                                      "ckpt_*")
    assert steps == list(range(16, 16 * 81, 16))


@pytest.mark.parametrize("tiny, name, signum", [(SB3_TINY, "sb3_*", signal.SIGINT), (JAX_TINY, "ckpt_*", signal.SIGTERM)])
def test_sigint_and_sigterm_write_a_checkpoint_before_exiting(tmp_path, tiny, name, signum):
    runs = tmp_path / "runs"
    process = subprocess.Popen([PYTHON, "-m", "mjquad_train.cli", *tiny, "--total-steps", str(16 * 10**5),
                                "--checkpoint-every", str(16 * 10**5), "--runs-dir", str(runs)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(runs.glob("*/progress.csv")):
        time.sleep(0.05)
    process.send_signal(signum)
    _, err = process.communicate(timeout=120)
    assert process.returncode == 128 + signum
    (run_dir,) = runs.iterdir()
    (checkpoint,) = (run_dir / "checkpoints").glob(name)
    steps = int(checkpoint.stem.split("_")[1]) * (16 if name == "ckpt_*" else 1)
    assert err.splitlines()[-1] == (f"mjquad train: stopped at {steps:,} env steps with a checkpoint; continue "
                                    f"with --resume {run_dir}")
    assert not (run_dir / "train.lock").exists()


# ----- one-line errors of every subcommand -----

@pytest.mark.parametrize("argv, message", [
    (["hover", "--seconds", "nan"], "mjquad hover: --seconds = nan: must be a finite number of seconds > 0"),
    (["render", "--policy", "polynomial", "--forest-seed", "-1"],
     "mjquad render: --forest-seed = -1: a variant seed must be >= 0"),
    (["eval", "--policy", "nosuch.npz", "--track", "forest_0", "--runs", "1"],
     "mjquad eval: 'nosuch.npz' is neither a baseline (polynomial) nor an existing policy file"),
    (["train", "--trainer", "jax", "--env", "PointReach-v0", "--set", "num_envs=0"],
     "mjquad train: PPOConfig field 'num_envs' = 0 must be at least 1"),
    (["train", "--trainer", "sb3", "--env", "PointReach-v0", "--set", "n_envs=0"],
     "mjquad train: SB3Config field 'n_envs' = 0 must be at least 1"),
])
def test_errors_are_one_line_with_status_2(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert mjquad_main(argv) == 2
    assert capsys.readouterr().err == message + "\n"
    assert list(tmp_path.iterdir()) == []  # no run folder, no output


def test_unknown_env_and_env_field_leave_no_run_folder(tmp_path, capsys):
    from mjquad.envs import env_ids

    assert mjquad_main(["train", "--env", "MjQuad-Nosuch-v0", "--runs-dir", str(tmp_path)]) == 2
    assert capsys.readouterr().err == ("mjquad train: --env 'MjQuad-Nosuch-v0': unknown env ID; available: "
                                       + ", ".join(["PointReach-v0"] + env_ids()) + "\n")
    assert mjquad_main(["train", "--env", "MjQuad-Forest-v0", "--env-set", "nosuch=1", "--runs-dir", str(tmp_path)]) == 2
    assert capsys.readouterr().err.startswith("mjquad train: --env-set nosuch=1: unknown task config field 'nosuch' (fields: ")
    assert list(tmp_path.iterdir()) == []


def test_debug_shows_the_traceback(capsys):
    with pytest.raises(ValueError, match="must be a finite number of seconds"):
        mjquad_main(["hover", "--seconds", "nan", "--debug"])


def test_a_non_utf8_track_is_one_line_and_validate_goes_on(tmp_path, capsys):
    bad = tmp_path / "latin1.yaml"
    bad.write_bytes("description: caf\xe9\n".encode("latin-1"))
    assert mjquad_main(["track", "validate", str(bad), "forest_0"]) == 1
    out, err = capsys.readouterr()
    assert err == f"FAIL {bad}: {bad.resolve()}: not UTF-8 text (byte 0xe9 at offset 16)\n"
    assert out.startswith("ok   forest_0 (forest, ")
    assert mjquad_main(["track", "show", str(bad)]) == 2
    assert capsys.readouterr().err == f"mjquad track show: {bad.resolve()}: not UTF-8 text (byte 0xe9 at offset 16)\n"


def test_a_scene_error_is_one_line(tmp_path, capsys):
    assert mjquad_main(["scene", "bake", str(tmp_path / "nosuch.xml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjquad scene bake: ") and err.count("\n") == 1


# ----- API points -----

def test_reset_options_are_refused_and_step_after_the_end_raises():
    import gymnasium

    import mjquad  # noqa: F401 (registers the IDs)

    env = gymnasium.make("MjQuad-Office-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError) as raised:
        env.reset(seed=0, options={"track": "office_1"})
    assert str(raised.value) == ("reset: option(s) 'track' not supported; reset takes no options (choose tracks "
                                 "when making the env: track=... or tracks=[...])")
    env.reset(seed=0)
    terminated = truncated = False
    while not (terminated or truncated):  # full thrust up: out of the flight volume
        _, _, terminated, truncated, _ = env.step(np.array([1.0, 0.0, 0.0, 0.0], dtype=np.float32))
    with pytest.raises(gymnasium.error.ResetNeeded, match=r"step\(\) after the episode ended"):
        env.step(np.zeros(4, dtype=np.float32))
    env.reset(seed=1)
    env.step(np.zeros(4, dtype=np.float32))
    env.close()


def test_a_fixed_scene_id_refuses_a_track_of_another_scene():
    import gymnasium

    import mjquad  # noqa: F401
    from mjquad.track.schema import resolve_track_path

    office = resolve_track_path("office_0")
    with pytest.raises(ValueError) as raised:
        gymnasium.make("MjQuad-Forest-v0", track=str(office))
    assert str(raised.value) == f"{office}: field 'scene' = 'office': a track of another scene; this env flies scene 'forest'"


def test_duplicate_waypoints_are_refused(tmp_path):
    from mjquad.track.schema import TrackError, read_track_yaml, resolve_track_path
    from mjquad.world.tracks import load_track

    import yaml

    raw = read_track_yaml(resolve_track_path("forest_0"))
    raw["waypoints"].insert(1, dict(raw["waypoints"][0]))
    raw.pop("guiding_path", None)
    path = tmp_path / "twice.yaml"
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(TrackError) as raised:
        load_track(path)
    position = raw["waypoints"][0]["position"]
    tolerance = raw["waypoints"][0]["tolerance"]
    assert str(raised.value) == (f"{path}: field 'waypoints[1].position' = "
                                 f"{np.array2string(np.asarray(position, float), precision=3, separator=', ', suppress_small=True)}"
                                 f": 0.000 m from waypoints[0], within the tolerance {tolerance:g} m: the two cannot "
                                 "be passed one after the other")


def test_a_policy_flown_on_another_track_warns(tmp_path):
    from mjquad.evaluation.evaluate import OtherTrackWarning, warn_if_trained_elsewhere
    from mjquad.evaluation.pilots import load_pilot
    from mjquad.paths import policies_dir

    pilot = load_pilot(str(policies_dir() / "forest_1.npz"))
    with pytest.warns(OtherTrackWarning) as caught:
        warn_if_trained_elsewhere(pilot, "forest_2")
    assert str(caught[0].message) == (f"{pilot.policy.source}: field 'metadata.track' = forest_1: the policy was "
                                      "trained on another track than forest_2")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warn_if_trained_elsewhere(pilot, "forest_1")


def test_yaml_exponent_without_a_dot(tmp_path):
    from mjquad.track.schema import TrackError, track_from_dict
    from mjquad_train.cli import resolve_config

    config = resolve_config("sb3", None, ["learning_rate_start=5e-4", "total_timesteps=1e6"])
    assert (config.learning_rate_start, config.total_timesteps) == (5e-4, 1_000_000)
    with pytest.raises(TrackError) as raised:
        track_from_dict({"scene": "forest", "start": {"position": [0, 0, 1]},
                         "waypoints": [{"position": [1, 0, 1], "direction": [1, 0, 0], "tolerance": "1e1"}]}, "t.yaml")
    assert str(raised.value) == ("t.yaml: field 'waypoints[0].tolerance' = '1e1': must be a finite number; YAML reads "
                                 "an exponent without a dot as text: write 1.0e1")


def test_written_files_get_mode_0644(tmp_path):
    from mjquad.fileio import atomic_write_text

    old = os.umask(0o077)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert oct((tmp_path / "a.txt").stat().st_mode & 0o777) == oct(FILE_MODE)
