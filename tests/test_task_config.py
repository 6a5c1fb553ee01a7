"""TaskConfig: the thesis's values, fresh instances, the speed-limit schedule, bad input."""

import dataclasses

import pytest

from mjquad.task.config import (
    ObservationVariant,
    TaskConfigError,
    default_task_config,
)


def test_defaults_are_table_5_1_and_100_hz():
    config = default_task_config()
    c = config.reward
    assert (c.progress, c.traveled_distance_per_path_length, c.waypoint) == (150.0, 0.008, 100.0)
    assert (c.orientation, c.angular_velocity, c.velocity) == (-0.3, -0.5, -0.2)
    assert (c.obstacle_avoidance, c.collision) == (0.1, -150.0)
    assert config.v_min_mps == 0.5
    assert config.control_dt_s == 0.01 and config.physics_substeps == 2
    assert config.physics_dt_s == pytest.approx(0.005)
    assert config.max_episode_steps == round(config.time_limit_s / 0.01)
    assert config.checkpoint_spacing_m == 1.0
    assert config.checkpoint_store_probability == 0.1
    assert config.checkpoint_reset_probability == 0.5
    assert config.checkpoint_failure_focus == 0.0  # the thesis's uniform checkpoint starts
    assert config.reduced_penalty_steps == 30
    assert config.observation == ObservationVariant.DEPTH


def test_each_call_gives_a_fresh_config():
    first = default_task_config()
    changed = dataclasses.replace(first, v_min_mps=1.0)
    assert default_task_config().v_min_mps == 0.5
    assert changed.v_min_mps == 1.0
    assert default_task_config() is not default_task_config()


def test_speed_limit_is_5_for_the_first_half_then_rises_in_steps():
    config = default_task_config()
    assert config.speed_limit_mps(0.0) == 5.0
    assert config.speed_limit_mps(0.499) == 5.0
    later = [config.speed_limit_mps(p) for p in (0.5, 0.6, 0.7, 0.8, 0.9, 1.0)]
    assert later[0] > 5.0
    assert all(b >= a for a, b in zip(later, later[1:]))
    assert len(set(later)) >= 3  # "several steps"
    assert config.speed_limit_mps() == 5.0  # training_progress defaults to 0
    assert default_task_config(eval_mode=True).speed_limit_mps() == later[-1]
    assert default_task_config(training_progress=0.7).speed_limit_mps() == config.speed_limit_mps(0.7)


def test_training_progress_is_the_fraction_of_the_run_done_in_numpy_and_jax():
    import jax.numpy as jnp

    from mjquad.task.curriculum import training_progress

    # One definition for the environments and the policy files: steps done / the run's steps.
    assert float(training_progress(64, 256)) == 0.25
    assert float(training_progress(300, 256)) == 1.0  # a run may overshoot its last update
    assert float(training_progress(0, 0)) == 0.0
    # Counted in updates (the JAX trainer), traced: the same fraction, in float32.
    assert float(training_progress(jnp.float32(3), 12, jnp)) == 0.25


def test_variants_switch_depth_and_yaw_constraint():
    assert default_task_config().uses_depth and default_task_config().constrains_yaw
    no_depth = default_task_config(observation="no_depth")
    assert not no_depth.uses_depth and no_depth.constrains_yaw
    privileged = default_task_config(observation="privileged")
    assert not privileged.uses_depth and not privileged.constrains_yaw


def test_eval_mode_never_resets_from_checkpoints():
    assert default_task_config().reset_probability == 0.5
    assert default_task_config(eval_mode=True).reset_probability == 0.0


@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"observation": "lidar"}, "observation"),
        ({"control_dt_s": 0.0}, "control_dt_s"),
        ({"physics_substeps": 0}, "physics_substeps"),
        ({"checkpoint_store_probability": 1.5}, "checkpoint_store_probability"),
        ({"speed_limit_schedule": ((0.2, 5.0),)}, "speed_limit_schedule"),
        ({"d_gp_max_m": float("nan")}, "d_gp_max_m"),
        ({"checkpoint_failure_focus": 1.2}, "checkpoint_failure_focus must be in \\[0, 1\\], got 1.2"),
        ({"checkpoint_failure_decay": -0.1}, "checkpoint_failure_decay must be in \\[0, 1\\], got -0.1"),
        ({"checkpoint_failure_lookback_m": float("inf")},
         "checkpoint_failure_lookback_m must be a finite number >= 0 \\(m\\), got inf"),
        ({"path_direction_weight_m": -0.5},
         "path_direction_weight_m must be a finite number >= 0 \\(m\\), got -0.5"),
        ({"training_collision_radius_m": 0.0},
         "training_collision_radius_m must be a finite number > 0, got 0.0"),
        ({"training_collision_radius_m": float("nan")},
         "training_collision_radius_m must be a finite number > 0, got nan"),
        ({"no_such_field": 1}, "no_such_field"),
    ],
)
def test_bad_values_name_the_field(overrides, field):
    with pytest.raises(TaskConfigError, match=field):
        default_task_config(**overrides)


def test_task_versions():
    from mjquad.task.config import FAST_SPEED_LIMIT_SCHEDULE, TASK_VERSIONS, versioned_task_config

    assert versioned_task_config("v0") == default_task_config()
    v1 = versioned_task_config("v1", eval_mode=True)
    assert (v1.over_speed, v1.speed_limit_schedule, v1.eval_mode) == (
        "saturating", FAST_SPEED_LIMIT_SCHEDULE, True)
    assert [v1.speed_limit_mps(p) for p in (0.0, 0.19, 0.2, 0.4, 0.59, 0.6, 1.0)] == [
        5.0, 5.0, 10.0, 15.0, 15.0, 20.0, 20.0]
    assert sorted(TASK_VERSIONS) == ["v0", "v1"]
    with pytest.raises(TaskConfigError, match="unknown task version 'v9'; known: \\['v0', 'v1'\\]"):
        versioned_task_config("v9")
    with pytest.raises(TaskConfigError, match="over_speed must be 'exponential' or 'saturating', got 'cliff'"):
        default_task_config(over_speed="cliff")
