"""A policy flies the task and the drone it was trained with (mjquad.evaluation.pilots).

What is tested and why:
- a non-default TaskConfig and Platform go through a policy file (format 2) and come back
  equal, field for field; the evaluation flies them (eval mode on top, overrides on top of
  that) and refuses a base config that would silently replace them;
- a format-2 file that lacks a field (written before it existed) reads it from its task
  version's defaults, and a field TaskConfig does not have is an error naming the file;
- the restored platform reaches the flight: the track is validated and the episodes end on
  the policy's own collision radius;
- format-1 files (the shipped policies/) read as they always flew: the fixed list of task
  settings laid onto the default config, every other field the default's, the stored
  platform (equal to the shipped one), the training progress from the metadata.
"""

import dataclasses
import json

import numpy as np
import pytest

from mjquad.evaluation.evaluate import evaluate
from mjquad.evaluation.generalize import trained_speed_limit
from mjquad.evaluation.pilots import (LEGACY_TASK_SETTINGS, PilotError, PolicyPilot,
                                      evaluation_config, load_pilot, pilot_platform,
                                      policy_training_progress, stored_task_config,
                                      trained_task_config)
from mjquad.paths import policies_dir
from mjquad.policy import FORMAT_VERSION, Policy
from mjquad.quad.params import load_platform
from mjquad.task.config import (RewardCoefficients, default_task_config, task_config_dict,
                                versioned_task_config)
from mjquad.track.schema import TrackError

PLATFORM = load_platform()


def _trained_config():
    return versioned_task_config(
        "v1", observation="depth_heading", time_limit_s=12.0, depth_rate_hz=50.0,
        control_latency_max_steps=2, mass_randomization_fraction=0.1, depth_noise_std_fraction=0.02,
        randomize_drag=False, reward=RewardCoefficients(progress=120.0, collision=-50.0),
        training_progress=0.3)


def _policy(config, platform, env_id="MjQuad-Forest-v1"):
    return Policy(layers=[(np.zeros((34, 4), np.float32), np.zeros(4, np.float32))],
                  activation="relu", log_std=np.zeros(4), obs_mean=np.zeros(34),
                  obs_var=np.ones(34), env_config=task_config_dict(config),
                  platform_params=dataclasses.asdict(platform), metadata={"env_id": env_id})


def test_task_config_and_platform_round_trip_through_a_policy_file(tmp_path):
    config = _trained_config()
    platform = dataclasses.replace(PLATFORM, mass_kg=0.9, collision_radius_m=0.3,
                                   drag_coeff_n_s_per_m=(0.3, 0.3, 0.5))
    path = _policy(config, platform).save(tmp_path / "p.npz")
    json.loads(str(np.load(path)["env_config"]))  # plain JSON
    loaded = Policy.load(path)
    assert loaded.format_version == FORMAT_VERSION == 2
    pilot = PolicyPilot(loaded)
    assert stored_task_config(loaded) == config
    assert trained_task_config(pilot) == config
    assert pilot_platform(pilot) == platform
    assert policy_training_progress(loaded) == 0.3
    assert trained_speed_limit(pilot) == config.speed_limit_mps(0.3) == 10.0  # v1 schedule
    assert pilot.observation == "depth_heading"
    flown = evaluation_config(pilot)
    assert flown == dataclasses.replace(config, eval_mode=True)
    assert flown.speed_limit_mps() == 20.0  # the final limit of its own (v1) schedule
    perturbed = evaluation_config(pilot, wind_force_max_n=1.0)
    assert perturbed == dataclasses.replace(flown, wind_force_max_n=1.0)
    with pytest.raises(PilotError, match="p.npz: the policy flies the task config"):
        evaluation_config(pilot, default_task_config())


def test_fields_missing_from_a_file_come_from_its_task_version(tmp_path):
    config = _trained_config()
    stored = task_config_dict(config)
    del stored["over_speed"], stored["speed_limit_schedule"]  # as if written before they existed
    policy = dataclasses.replace(_policy(config, PLATFORM), env_config=stored)
    restored = stored_task_config(Policy.load(policy.save(tmp_path / "p.npz")))
    assert restored == config  # v1's over_speed and schedule
    stored["path_search_window_m"] = 3.0
    policy = dataclasses.replace(policy, env_config=stored, source="old.npz")
    with pytest.raises(PilotError, match=r"old.npz: field 'env_config'.*path_search_window_m"):
        stored_task_config(policy)


def test_the_restored_platform_is_the_one_flown():
    large = dataclasses.replace(PLATFORM, collision_radius_m=0.4)
    config = default_task_config()
    with pytest.raises(TrackError, match="collision radius 0.4 m"):
        evaluate(PolicyPilot(_policy(config, large, "MjQuad-ObstacleCourse-v0")),
                 "obstacle_course_0", runs=1)
    small = dataclasses.replace(PLATFORM, collision_radius_m=0.3)
    flown = evaluate(PolicyPilot(_policy(config, small, "MjQuad-Forest-v0")), "forest_0", runs=1)
    assert flown.log.collision_radius_m == 0.3


@pytest.mark.parametrize("name", ["forest_0.v0_jax", "forest_random", "office_0.no_depth"])
def test_format_1_files_read_as_they_flew(name, tmp_path):
    path = policies_dir() / f"{name}.npz"
    policy = Policy.load(path)
    assert policy.format_version == 1
    pilot = load_pilot(str(path))
    flown = evaluation_config(pilot)
    defaults = default_task_config()
    stored = policy.env_config
    for field in dataclasses.fields(defaults):
        value = getattr(flown, field.name)
        if field.name == "eval_mode":
            assert value is True
        elif field.name == "observation":
            assert value.value == stored["observation"]
        elif field.name in LEGACY_TASK_SETTINGS and field.name in stored:
            expected = stored[field.name]
            if field.name == "reward":
                expected = RewardCoefficients(**expected)
            elif field.name == "speed_limit_schedule":
                expected = tuple(tuple(entry) for entry in expected)
            assert value == expected, field.name
        else:
            assert value == getattr(defaults, field.name), field.name
    assert pilot_platform(pilot) == PLATFORM
    assert policy_training_progress(policy) == policy.metadata.get("training_progress")
    # Saved again, it stays a format-1 file (its env config is not a complete one).
    assert Policy.load(policy.save(tmp_path / "again.npz")).format_version == 1


def test_shipped_curriculum_stage():
    # The earlier forest_0 policy was exported at 67 % of its run: the stage of v_max 10 m/s (0.625 .. 0.75).
    assert trained_speed_limit(load_pilot(str(policies_dir() / "forest_0.v0_jax.npz"))) == 10.0
