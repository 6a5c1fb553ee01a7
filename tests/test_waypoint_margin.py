"""The `waypoint_margin_m` world keyword of the procedural IDs: a bank drawn with a smaller margin
than the families' default (0.75 m beyond the collision radius) keeps that margin and no more,
is cached in a folder of its own, and travels from `mjquad train --env-set` to the env and back
on --resume; a bad value or a fixed-track ID is refused by name."""

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import yaml

from mjquad.backends.mujoco_cpu import make_env
from mjquad.envs import get_spec, register_envs
from mjquad.quad.params import load_platform
from mjquad.scene import random_forest, random_mixed
from mjquad.scene.random_mixed import TURNING, sample_mixed_variants
from mjquad.scene.variant_cache import with_waypoint_margin
from mjquad.task.mixed_obstacles import obstacles_sdf
from mjquad.track.clearances import PROCEDURAL_WAYPOINT_MARGIN_M

MARGIN = 0.25
# Seeds 5..9 of MjQuad-MixedTurns: ~1.2 s to draw and build; 5 and 9 are turning tracks without
# gates.
FIRST_SEED, COUNT = 5, 5


@pytest.fixture(scope="module")
def env():
    return make_env("MjQuad-MixedTurns-v1", num_variants=COUNT, first_seed=FIRST_SEED,
                    waypoint_margin_m=MARGIN)


def test_mixed_turns_bank_keeps_the_smaller_margin_and_no_more(env):
    radius = load_platform().collision_radius_m
    world = env.world
    assert world.track_names == tuple(f"mixed_random_{seed}"
                                      for seed in range(FIRST_SEED, FIRST_SEED + COUNT))
    # The same variants through the cache give which waypoints sit in a gate (its bars frame the
    # waypoint on purpose); their tracks are the env's.
    variants = sample_mixed_variants(range(FIRST_SEED, FIRST_SEED + COUNT),
                                     dataclasses.replace(TURNING, waypoint_margin_m=MARGIN))
    bank = world.bank
    nearest = math.inf
    for index, variant in enumerate(variants):
        count = int(bank.waypoint_count[index])
        np.testing.assert_array_equal(bank.waypoint_positions_m[index, :count],
                                      variant.track.waypoint_positions)
        points = np.vstack([bank.start_position_m[index], bank.waypoint_positions_m[index, :count]])
        sdf = obstacles_sdf(world.context.trunks, np.array([index]), points[None])[0]
        gated = np.zeros(len(points), bool)
        gated[1 + np.asarray(variant.gate_waypoints, int)] = True
        assert sdf[~gated].min() >= radius + MARGIN - 1e-9
        nearest = min(nearest, float(sdf[~gated].min()))
    # The default margin keeps every obstacle >= radius + 0.75 (1.0 m) away; this bank does not:
    # measured 0.5148 m (seed 5, a turning track without gates; seed 9: 0.5346 m).
    assert nearest < radius + PROCEDURAL_WAYPOINT_MARGIN_M


def test_gymnasium_make_passes_the_margin_to_the_same_bank(env):
    register_envs()
    made = gym.make("MjQuad-MixedTurns-v1", num_variants=COUNT, first_seed=FIRST_SEED,
                    waypoint_margin_m=MARGIN)
    np.testing.assert_array_equal(made.unwrapped.world.context.trunks.capsule_radius_m,
                                  env.world.context.trunks.capsule_radius_m)
    made.close()


def test_a_margin_is_a_cache_folder_of_its_own(env):
    radius = load_platform().collision_radius_m
    smaller = with_waypoint_margin(TURNING, MARGIN)
    assert random_mixed.cache_dir(smaller, radius) != random_mixed.cache_dir(TURNING, radius)
    assert all((random_mixed.cache_dir(smaller, radius) / f"{seed}.npz").is_file()
               for seed in range(FIRST_SEED, FIRST_SEED + COUNT))  # the env's bank went there
    forest = random_forest.ForestDistribution()
    assert (random_forest.cache_dir(with_waypoint_margin(forest, MARGIN), radius)
            != random_forest.cache_dir(forest, radius))
    # The default margin given explicitly is the default bank; 1 and 1.0 are one bank.
    assert with_waypoint_margin(TURNING, PROCEDURAL_WAYPOINT_MARGIN_M) == TURNING
    assert (random_mixed.cache_dir(with_waypoint_margin(TURNING, 1), radius)
            == random_mixed.cache_dir(with_waypoint_margin(TURNING, 1.0), radius))


@pytest.mark.parametrize("env_id", ["MjQuad-ForestRandom-v0", "MjQuad-MixedRandom-v1",
                                    "MjQuad-MixedTurns-v1"])
@pytest.mark.parametrize("margin, shown", [(-0.1, "-0.1"), (math.nan, "nan"),
                                           (math.inf, "inf"), ("wide", "'wide'"),
                                           ("0.5", "'0.5'")])
def test_a_bad_margin_is_refused_by_name(env_id, margin, shown):
    with pytest.raises(ValueError, match=rf"waypoint_margin_m must be a finite number >= 0 "
                                         rf"\(m\), got {shown}$"):
        get_spec(env_id).world(num_variants=1, waypoint_margin_m=margin)


def test_a_fixed_track_id_refuses_the_margin():
    message = (r"MjQuad-Forest-v1 flies fixed tracks; num_variants, first_seed, processes and "
               r"waypoint_margin_m are for the procedural families")
    with pytest.raises(ValueError, match=message):
        get_spec("MjQuad-Forest-v1").world(waypoint_margin_m=MARGIN)
    with pytest.raises(ValueError, match=message):
        make_env("MjQuad-Forest-v1", waypoint_margin_m=MARGIN)


def test_train_cli_takes_the_margin_as_a_float(capsys):
    from mjquad_train.cli import main

    base = ["--env", "MjQuad-MixedTurns-v1", "--show-config", "--env-set", "num_variants=4"]
    for text, value in (("0.25", 0.25), ("1", 1.0), ("1e-1", 0.1)):
        assert main([*base, "--env-set", f"waypoint_margin_m={text}"]) == 0
        env_kwargs = yaml.safe_load(capsys.readouterr().out)["env_kwargs"]
        assert env_kwargs == {"num_variants": 4, "waypoint_margin_m": value}
        assert isinstance(env_kwargs["waypoint_margin_m"], float)
    assert main([*base, "--env-set", "waypoint_margin_m=wide"]) == 2
    assert ("--env-set waypoint_margin_m=wide: 'waypoint_margin_m' = 'wide' should be of type "
            "float") in capsys.readouterr().err


def test_a_run_records_the_margin_and_a_resume_builds_its_env_again(tmp_path, capsys):
    """A 16-step SB3 run on a MixedTurns bank of 2 variants: config.yaml keeps the margin, and
    --resume reads back the env keywords it builds the env from (--show-config prints them)."""
    from mjquad_train.cli import main

    env_set = ["--env-set", f"waypoint_margin_m={MARGIN}", "--env-set", "num_variants=2",
               "--env-set", f"first_seed={FIRST_SEED}"]
    status = main(["--trainer", "sb3", "--env", "MjQuad-MixedTurns-v1", *env_set, "--set", "n_envs=2",
                   "--set", "n_steps=8", "--set", "batch_size=8", "--set", "n_epochs=1",
                   "--set", "policy_hidden=[8]", "--set", "value_hidden=[8]", "--total-steps", "16",
                   "--eval-every", "0", "--no-tensorboard", "--no-progress", "--runs-dir", str(tmp_path)])
    assert status == 0
    (run_dir,) = tmp_path.iterdir()
    expected = {"waypoint_margin_m": MARGIN, "num_variants": 2, "first_seed": FIRST_SEED}
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["env_kwargs"] == expected
    capsys.readouterr()
    assert main(["--resume", str(run_dir), "--show-config"]) == 0
    env_kwargs = yaml.safe_load(capsys.readouterr().out)["env_kwargs"]
    assert env_kwargs == expected and isinstance(env_kwargs["waypoint_margin_m"], float)
