"""What flies the drone in an evaluation: a trained policy file or a baseline, behind one interface.

A pilot has a `name`, the `observation` variant the task must compute for it ("depth",
"no_depth" or "privileged"), `start(world, track, num_envs)` called once before the episodes,
and `act(observation (N, obs), physics: PhysicsState (N, ...), time_s) -> actions (N, 4)` in
[-1, 1]. Policies read only the observation; baselines may read the full physics state.

A policy flies the task and the drone it was trained with, restored from its file
(mjquad.policy): `trained_task_config` and `pilot_platform`, which every flight of a pilot
(evaluate, generalize, robustness, render, view, the trainers' periodic evaluation) reads
through `evaluation_config` and `pilot_platform`. A format-2 file stores every TaskConfig and
Platform field. A format-1 file (the shipped policies/) is read as it always flew: the task
settings of LEGACY_TASK_SETTINGS laid onto the caller's base config (default: its task
version's), and its stored platform.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Protocol

import numpy as np

from mjquad.baselines import BASELINES, PolynomialPilot, PolynomialSettings
from mjquad.policy import Policy
from mjquad.quad.params import Platform, PlatformConfigError, load_platform, platform_from_dict
from mjquad.task.config import (ObservationVariant, RewardCoefficients, TaskConfig,
                                TaskConfigError, default_task_config, task_config_from_dict,
                                versioned_task_config)
from mjquad.task.observation import OBSERVATION_SIZES
from mjquad.world.specs import UnknownEnvIdError, get_spec


class PilotError(ValueError):
    """A pilot name that is neither a baseline nor a readable policy file, or a policy file
    whose stored task config or platform cannot be read or used as asked."""


class Pilot(Protocol):
    name: str
    observation: str

    def start(self, world, track, num_envs: int) -> None: ...

    def act(self, observation, physics, time_s: float) -> np.ndarray: ...


def observation_variant_of(policy: Policy) -> str:
    """The observation variant a policy was trained on: from its env config, else its input size."""
    stored = policy.env_config.get("observation")
    if stored is not None:
        return ObservationVariant(stored).value
    # A file without it predates depth_heading (files record their variant), so 34 is depth.
    matches = [variant.value for variant, size in OBSERVATION_SIZES.items()
               if size == policy.obs_size and variant != ObservationVariant.DEPTH_HEADING]
    if len(matches) != 1:
        raise PilotError(f"{policy.source}: field 'env_config': no 'observation' and the input "
                         f"size {policy.obs_size} matches no observation variant "
                         f"({ {v.value: s for v, s in OBSERVATION_SIZES.items()} })")
    return matches[0]


class PolicyPilot:
    """A trained policy (mjquad.policy file): deterministic action from the observation."""

    def __init__(self, policy: Policy, name: str | None = None):
        self.policy = policy
        self.name = name or Path(policy.source).stem
        self.observation = observation_variant_of(policy)

    def start(self, world, track, num_envs: int) -> None:
        expected = OBSERVATION_SIZES[ObservationVariant(world.config.observation)]
        if expected != self.policy.obs_size:
            raise PilotError(f"{self.policy.source}: policy takes {self.policy.obs_size} inputs, "
                             f"the '{world.config.observation.value}' observation has {expected}")

    def act(self, observation, physics, time_s: float) -> np.ndarray:
        return self.policy.act(observation)


def load_pilot(spec: str) -> Pilot:
    """A baseline by name (see mjquad.baselines.BASELINES), "polynomial@V" for the polynomial
    baseline slowed to a mean speed of at most V m/s, or a policy .npz file by path."""
    if spec in BASELINES:
        return BASELINES[spec]()
    if spec.startswith("polynomial@"):
        return PolynomialPilot(PolynomialSettings(mean_speed_cap_mps=_mean_speed(spec)))
    path = Path(spec)
    if not path.is_file():
        raise PilotError(f"'{spec}' is neither a baseline ({', '.join(BASELINES)}) nor an "
                         "existing policy file")
    return PolicyPilot(Policy.load(path))


# The TaskConfig fields that format-1 policy files were flown with (those that change the
# task's dynamics or observation); the rest of their env config was never read, and reading it
# now would change how they fly.
LEGACY_TASK_SETTINGS = frozenset({
    "control_dt_s", "physics_substeps", "time_limit_s", "d_gp_max_m", "depth_max_range_m",
    "depth_fov_deg", "depth_pitch_deg", "visible_point_step_m", "visible_point_max_ahead_m",
    "visible_point_los_step_m", "visible_line_clearance_m", "v_min_mps", "path_search_behind_m",
    "path_search_ahead_m", "over_speed", "speed_limit_schedule", "reward"})


def _mean_speed(spec: str) -> float:
    text = spec.removeprefix("polynomial@")
    try:
        speed = float(text)
    except ValueError:
        speed = math.nan
    if not (math.isfinite(speed) and speed > 0):
        raise PilotError(f"'{spec}': the mean speed after 'polynomial@' must be a number of m/s "
                         f"> 0, got {text!r}")
    return speed


def policy_task_version(policy: Policy) -> str:
    """The task version (mjquad.task.config.TASK_VERSIONS) of the env ID a policy was trained
    on (its metadata's env_id); "v0" for an ID the registry does not hold (or none)."""
    try:
        return get_spec(policy.metadata.get("env_id")).version
    except UnknownEnvIdError:
        return "v0"


def _legacy_task_config(policy: Policy, base: TaskConfig) -> TaskConfig:
    stored = policy.env_config
    settings = {name: stored[name] for name in LEGACY_TASK_SETTINGS & set(stored)}
    if "speed_limit_schedule" in settings:
        settings["speed_limit_schedule"] = tuple(tuple(p) for p in settings["speed_limit_schedule"])
    if isinstance(settings.get("reward"), dict):
        settings["reward"] = RewardCoefficients(**settings["reward"])
    elif "reward" in settings:
        del settings["reward"]
    return dataclasses.replace(base, **settings)


def stored_task_config(policy: Policy, base: TaskConfig | None = None) -> TaskConfig | None:
    """The TaskConfig a policy was trained with, as its file stores it (module docstring); None
    for a policy that stores none. A format-1 file's settings go onto `base` (default: its task
    version's config); a format-2 file's fields missing from it keep its task version's values.
    PilotError names the file and field of a config that cannot be read."""
    if not policy.env_config:
        return None
    version_defaults = versioned_task_config(policy_task_version(policy))
    try:
        if policy.format_version < 2:
            return _legacy_task_config(policy, base if base is not None else version_defaults)
        return task_config_from_dict(policy.env_config, version_defaults,
                                     f"{policy.source}: field 'env_config'")
    except (TaskConfigError, TypeError) as error:
        raise PilotError(f"{policy.source}: field 'env_config': {error}") from None


def trained_task_config(pilot: Pilot, base: TaskConfig | None = None) -> TaskConfig:
    """The task a pilot flies, before the evaluation's settings: a policy's stored TaskConfig
    (stored_task_config), else `base` (default: the default config, which randomizes the drag
    per run). A format-2 policy flies its own task: passing `base` for it is a PilotError
    (change its fields with evaluation_config's overrides)."""
    policy = pilot.policy if isinstance(pilot, PolicyPilot) else None
    stored = stored_task_config(policy, base) if policy is not None else None
    if stored is None:
        return base if base is not None else default_task_config()
    if base is not None and policy.format_version >= 2:
        raise PilotError(f"{policy.source}: the policy flies the task config it was trained "
                         "with; pass the fields to change as overrides, not a base config")
    return stored


def evaluation_config(pilot: Pilot, base: TaskConfig | None = None, **overrides) -> TaskConfig:
    """The task config of an evaluation: the pilot's task (trained_task_config) in eval mode
    (track start, no checkpoint resets, final speed limit) with the pilot's observation, and
    `overrides` (TaskConfig fields, e.g. the perturbation of a robustness sweep) on top."""
    fields = {f.name for f in dataclasses.fields(TaskConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise TaskConfigError(f"evaluation overrides: unknown task config field(s) {unknown}")
    return dataclasses.replace(trained_task_config(pilot, base), eval_mode=True,
                               observation=pilot.observation, **overrides)


def pilot_platform(pilot: Pilot) -> Platform:
    """The platform a pilot flies: the one a policy file stores (either format), else the
    shipped models/platform.yaml (a baseline plans for whatever platform it is flown on)."""
    policy = pilot.policy if isinstance(pilot, PolicyPilot) else None
    if policy is None or not policy.platform_params:
        return load_platform()
    try:
        return platform_from_dict(policy.platform_params, f"{policy.source}: field 'platform_params'")
    except PlatformConfigError as error:
        raise PilotError(str(error)) from None


def policy_training_progress(policy: Policy) -> float | None:
    """The training progress a policy was exported at (mjquad.task.curriculum.training_progress):
    its stored TaskConfig's (format 2) or its metadata's (format 1); None where not recorded."""
    if policy.format_version >= 2:
        progress = policy.env_config.get("training_progress")
    else:
        progress = policy.metadata.get("training_progress")
    return None if progress is None else float(progress)
