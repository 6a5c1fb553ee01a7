"""What flies the drone in an evaluation: a trained policy file or a baseline, behind one interface.

A pilot has a `name`, the `observation` variant the task must compute for it ("depth",
"no_depth" or "privileged"), `start(world, track, num_envs)` called once before the episodes,
and `act(observation (N, obs), physics: PhysicsState (N, ...), time_s) -> actions (N, 4)` in
[-1, 1]. Policies read only the observation; baselines may read the full physics state.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Protocol

import numpy as np

from mjquad.baselines import BASELINES
from mjquad.policy import Policy
from mjquad.task.config import ObservationVariant, RewardCoefficients, TaskConfig
from mjquad.task.observation import OBSERVATION_SIZES


class PilotError(ValueError):
    """A pilot name that is neither a baseline nor a readable policy file."""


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
    """A baseline by name (see mjquad.baselines.BASELINES) or a policy .npz file by path."""
    if spec in BASELINES:
        return BASELINES[spec]()
    path = Path(spec)
    if not path.is_file():
        raise PilotError(f"'{spec}' is neither a baseline ({', '.join(BASELINES)}) nor an "
                         "existing policy file")
    return PolicyPilot(Policy.load(path))


def policy_task_settings(policy: Policy) -> dict:
    """The TaskConfig fields stored in a policy's env config that change the task's dynamics or
    observation (timing, sensor, limits), converted back from JSON."""
    keep = {"control_dt_s", "physics_substeps", "time_limit_s", "d_gp_max_m",
            "depth_max_range_m", "depth_fov_deg", "depth_pitch_deg", "visible_point_step_m",
            "visible_point_max_ahead_m", "visible_point_los_step_m",
            "visible_line_clearance_m", "v_min_mps", "path_search_behind_m",
            "path_search_ahead_m", "over_speed"}
    stored = policy.env_config
    settings = {name: stored[name] for name in keep if name in stored}
    if "speed_limit_schedule" in stored:
        settings["speed_limit_schedule"] = tuple(tuple(p) for p in stored["speed_limit_schedule"])
    if isinstance(stored.get("reward"), dict):
        settings["reward"] = RewardCoefficients(**stored["reward"])
    return settings


def evaluation_config(pilot: Pilot, base: TaskConfig | None = None) -> TaskConfig:
    """The task config of an evaluation: eval mode (track start, no checkpoint resets, final
    speed limit) and the pilot's observation (and, for a policy, its stored task settings) on
    top of `base` (default: the default config, which randomizes the drag per run)."""
    from mjquad.task.config import default_task_config

    config = base if base is not None else default_task_config()
    overrides = {"eval_mode": True, "observation": pilot.observation}
    if isinstance(pilot, PolicyPilot):
        overrides.update(policy_task_settings(pilot.policy))
    return dataclasses.replace(config, **overrides)
