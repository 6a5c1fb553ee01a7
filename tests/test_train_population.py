"""Independent runs in one program (PPOConfig.num_runs): each run is exactly a lone run on its env
variant, and on MJX each run's environments fly their own track."""

import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

from mjquad_train.jax_ppo import PPOConfig, make_train
from mjquad_train.toy_env import PointReachJax


class MirroredPointReach:
    """PointReach with two variants: variant 1 flips the sign of the action."""

    observation_size = PointReachJax.observation_size
    action_size = PointReachJax.action_size
    num_variants = 2

    def __init__(self):
        self.base = PointReachJax()

    def reset(self, rng, variant=0):
        state = self.base.reset(rng)
        return state._replace(info={**state.info, "action_sign": 1.0 - 2.0 * jax.numpy.asarray(variant, "float32")})

    def step(self, state, action):
        return self.base.step(state, action * state.info["action_sign"])  # info (and the sign) carries over


class PinnedVariant:
    """One variant of an env, as a lone run sees it."""

    def __init__(self, env, variant):
        self.env, self.variant = env, variant
        self.observation_size, self.action_size = env.observation_size, env.action_size

    def reset(self, rng):
        return self.env.reset(rng, variant=self.variant)

    def step(self, state, action):
        return self.env.step(state, action)


SMALL = dict(total_timesteps=16 * 8 * 3, num_envs=16, num_steps=8, num_minibatches=2, update_epochs=2,
             updates_per_chunk=3, policy_hidden=(16, 16), value_hidden=(16, 16), seed=3)


def flat_params(train, state, run=None):
    policy = train.export_policy(state, run=run or 0)
    return np.concatenate([np.ravel(array) for layer in policy.layers for array in layer])


def test_each_run_of_a_population_equals_a_lone_run_on_its_variant():
    env = MirroredPointReach()
    population = make_train(PPOConfig(num_runs=2, **SMALL), env)
    state = population(jax.random.PRNGKey(SMALL["seed"]))
    assert population.env_steps(state) == SMALL["total_timesteps"]
    for run in range(2):
        lone = make_train(PPOConfig(**SMALL), PinnedVariant(env, run))
        lone_state = lone(jax.random.fold_in(jax.random.PRNGKey(SMALL["seed"]), run))
        np.testing.assert_allclose(flat_params(population, state, run), flat_params(lone, lone_state), atol=1e-5)
    # The two runs learned different things (their actions act in opposite directions).
    assert np.abs(flat_params(population, state, 0) - flat_params(population, state, 1)).max() > 1e-3


def test_population_needs_enough_variants():
    with pytest.raises(ValueError, match="num_runs"):
        make_train(PPOConfig(num_runs=2, **SMALL), PointReachJax())


def test_population_checkpoint_restores_every_run():
    env = MirroredPointReach()
    train = make_train(PPOConfig(num_runs=2, **SMALL), env)
    state = train.init(jax.random.PRNGKey(0))
    state, _ = train.run_chunk(state, 1)
    host = train.shard0(state)
    template = train.checkpoint_template()
    assert jax.tree.map(np.shape, host) == jax.tree.map(lambda leaf: leaf.shape, template)
    restored = train.init(None, restored=host)
    for run in range(2):
        np.testing.assert_array_equal(flat_params(train, restored, run), flat_params(train, state, run))
    assert train.env_steps(restored) == train.env_steps(state)


def test_each_run_of_a_population_has_its_own_speed_gate():
    from mjquad_train.speed_gate import SuccessGatedCurriculum

    schedule = ((0.0, 5.0), (0.2, 10.0), (0.4, 15.0))
    config = PPOConfig(num_runs=2, **{**SMALL, "total_timesteps": 16 * 8 * 10, "updates_per_chunk": 5},
                       speed_gate_success=0.1, speed_gate_window=2)
    train = make_train(config, MirroredPointReach(), speed_schedule=schedule)
    chunks = []
    state = train(jax.random.PRNGKey(0), lambda state, log: chunks.append(log))
    log = {name: np.concatenate([chunk[name] for chunk in chunks], axis=-1) for name in chunks[0]}  # (R, K)
    for run in range(2):
        replay = SuccessGatedCurriculum(schedule, 0.1, 2)
        expected = [replay.update((update + 1) / 10, successes, episodes) for update, (successes, episodes)
                    in enumerate(zip(log["episode/success"][run], log["episode/count"][run]))]
        np.testing.assert_allclose(log["curriculum/progress"][run], expected, rtol=1e-6)
        assert train.progress(state, run) == pytest.approx(replay.progress(1.0))
    # The runs learn opposite actions from different keys: their gates did not move together.
    assert not np.array_equal(log["curriculum/progress"][0], log["curriculum/progress"][1])


def _train_tiny_population(tracks, runs_dir) -> int:
    from mjquad_train.cli import main

    return main(["--trainer", "jax", "--env", "MjQuad-Forest-v0", "--tracks", *tracks,
                 "--env-set", "observation=privileged", "--set", f"num_runs={len(tracks)}", "--set", "num_envs=8",
                 "--set", "num_steps=4", "--set", "num_minibatches=2", "--set", "update_epochs=1",
                 "--set", "policy_hidden=[8,8]", "--set", "value_hidden=[8,8]", "--set", "updates_per_chunk=1",
                 "--total-steps", "32", "--eval-every", "0", "--no-tensorboard", "--no-progress",
                 "--runs-dir", str(runs_dir)])


def test_cli_population_on_mjx_writes_one_policy_per_track(tmp_path):
    from mjquad.policy import Policy
    from mjquad.task.observation import observation_size

    status = _train_tiny_population(["forest_0", "forest_1"], tmp_path)
    assert status == 0
    (run_dir,) = tmp_path.iterdir()
    resolved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert resolved["env_kwargs"] == {"tracks": ["forest_0", "forest_1"], "observation": "privileged"}
    header = (run_dir / "progress.csv").read_text().splitlines()[0].split(",")
    assert "forest_1/episode/success" in header and "forest_1/episode/mean_speed_mps" in header
    assert "track_start/success" in header and "forest_1/track_start/success" in header  # the MJX env's flag
    for run, track in enumerate(("forest_0", "forest_1")):
        policy = Policy.load(run_dir / "policies" / f"{track}.npz")
        assert policy.metadata["track"] == track and policy.metadata["run"] == run
        assert policy.env_config["observation"] == "privileged"
        assert policy.layers[0][0].shape[0] == observation_size("privileged")


def test_seeds_of_one_track_are_files_of_their_own_that_name_the_track(tmp_path):
    # `--tracks forest_0 forest_0`: two seeds side by side. The files are forest_0.run0/.run1, and
    # each policy's metadata names forest_0, the track `mjquad eval --track forest_0` checks it against.
    from mjquad.policy import Policy

    assert _train_tiny_population(["forest_0", "forest_0"], tmp_path) == 0
    (run_dir,) = tmp_path.iterdir()
    for run in range(2):
        policy = Policy.load(run_dir / "policies" / f"forest_0.run{run}.npz")
        assert (policy.metadata["track"], policy.metadata["run"]) == ("forest_0", run)


def test_mjx_reset_variant_pins_the_track():
    from mjquad.backends.mjx import make_env

    env = make_env("MjQuad-Forest-v0", tracks=["forest_0", "forest_1", "forest_2"], observation="no_depth")
    states = jax.vmap(lambda key: env.reset(key, variant=2))(jax.random.split(jax.random.PRNGKey(0), 16))
    assert np.all(np.asarray(states.info["track_id"]) == 2)
    np.testing.assert_array_equal(np.asarray(states.info["track_mask"])[0], [False, False, True])
    default = jax.vmap(env.reset)(jax.random.split(jax.random.PRNGKey(0), 64))
    assert len(np.unique(np.asarray(default.info["track_id"]))) > 1  # unpinned resets sample the tracks


POPULATION_INIT_SCRIPT = """
import jax
import numpy as np
from mjquad_train.jax_ppo import PPOConfig, make_train
from test_train_population import MirroredPointReach  # python -c runs in tests/

train = make_train(PPOConfig(num_runs=2, num_envs=4, num_steps=4, num_minibatches=1), MirroredPointReach())
weights = train.shard0(train.init(jax.random.PRNGKey(0)))["params"]["value"]["layers"][1]["weight"]
print("shape", *weights.shape)
print("identity_error", float(np.abs(weights[0].T @ weights[0] - 2.0 * np.eye(weights.shape[-1])).max()))
"""


def test_two_runs_of_the_default_networks_initialise_on_the_cpu():
    # XLA's CPU runtime deadlocked on the vmapped orthogonal init of two runs of the default
    # networks (several batched QR decompositions in one program): the run never started. The
    # subprocess and its timeout turn a relapse into a failure instead of a hung test run.
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    result = subprocess.run([sys.executable, "-c", POPULATION_INIT_SCRIPT], env=env, capture_output=True, text=True,
                            timeout=120, cwd=Path(__file__).parent)
    assert result.returncode == 0, result.stderr[-3000:]
    values = dict(line.split(maxsplit=1) for line in result.stdout.splitlines())
    assert values["shape"] == "2 512 512"  # (runs, the value network's second 512 x 512 layer)
    # Orthogonal init with gain sqrt(2): W^T W = 2 I.
    assert float(values["identity_error"]) < 1e-4
