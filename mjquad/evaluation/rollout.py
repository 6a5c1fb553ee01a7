"""Fly episodes of a pilot in the CPU environment and log everything the metrics and plots need.

Episodes run on the task runner of a `MjQuadVectorEnv` (N runs at once on a mujoco.batch thread
pool) or of a `MjQuadEnv` (one run, for rendering). The runner is stepped directly rather than
through the Gymnasium API: it does not reset finished episodes, so each run's last state (the
crash location) stays readable. All runs start together from the track start (eval mode); a run
that has ended keeps being stepped until every run has ended, but nothing after its end counts.

Randomness: run i is seeded with seed + i (the environment's own rule); in eval mode its only
random draw is the drag coefficients, uniformly in nominal * [1 - r, 1 + r] (models/platform.yaml).
Policies and baselines act deterministically, so the runs differ through the drag alone and a
seed reproduces an evaluation exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from mjquad.quad.controller import rotor_thrust
from mjquad.task.step import context_sdf
from mjquad.task.reward import REWARD_TERMS
from mjquad.task.termination import END_REASONS

# Why a run ended, in the order the termination flags are checked.
# "timeout": the task's time limit; "stopped": the caller's max_steps (e.g. a short video).
OUTCOMES = END_REASONS + ("timeout", "stopped")


@dataclass
class FlightLog:
    """Per-run time series of N runs over T control steps (index 0 = the start state)."""

    track: str
    pilot: str
    control_dt_s: float
    collision_radius_m: float
    waypoint_count: int
    seeds: np.ndarray  # (N,) int
    time_s: np.ndarray  # (T + 1,)
    position_m: np.ndarray  # (N, T + 1, 3)
    velocity_mps: np.ndarray  # (N, T + 1, 3)
    quaternion: np.ndarray  # (N, T + 1, 4)
    body_rates_radps: np.ndarray  # (N, T + 1, 3)
    thrust_n: np.ndarray  # (N, T + 1) collective thrust of the rotors
    sdf_m: np.ndarray  # (N, T + 1) signed distance of the drone's centre to obstacles
    waypoints_passed: np.ndarray  # (N, T + 1) int
    actions: np.ndarray  # (N, T, 4) normalized actions sent before step t + 1
    reward: np.ndarray  # (N, T)
    reward_terms: dict  # name -> (N, T) scaled terms c_* r_*, summing to reward
    end_step: np.ndarray  # (N,) int: index of the last valid sample
    outcome: np.ndarray  # (N,) str, one of OUTCOMES

    @property
    def num_runs(self) -> int:
        return int(self.position_m.shape[0])

    def valid(self) -> np.ndarray:
        """(N, T + 1) bool: the samples up to and including each run's end."""
        return np.arange(self.time_s.shape[0])[None, :] <= self.end_step[:, None]


def _outcome(termination, index: int) -> str:
    for name in OUTCOMES[:5]:
        if bool(getattr(termination, name)[index]):
            return name
    return "timeout"


def fly(env, pilot, track, seed: int = 0,
        on_step: Callable[[int, object], None] | None = None,
        max_steps: int | None = None) -> FlightLog:
    """Fly one episode per environment of `env` (MjQuadEnv or MjQuadVectorEnv) with `pilot`.

    track: the mjquad.track.Track that env was built for; on_step(step, env): called after the
    reset (step 0) and after each control step while any run is going, e.g. to render frames;
    max_steps: stop after this many control steps (runs still going end as "stopped").
    """
    runner, world = env.runner, env.world
    num_envs = runner.num_envs
    seeds = np.arange(num_envs) + int(seed)
    pilot.start(world, track, num_envs)
    runner.seed([int(s) for s in seeds])
    observation = runner.reset(np.arange(num_envs))
    physics = env.physics.read()
    config, context = world.config, world.context

    def sample(state, task_state):
        return dict(position=state.position_m, velocity=state.velocity_mps,
                    quaternion=state.quaternion, rates=state.body_rates_radps,
                    thrust=rotor_thrust(state.rotor_speeds_radps, world.platform).sum(axis=-1),
                    sdf=context_sdf(context, task_state.track_id, state.position_m, np),
                    passed=np.asarray(task_state.next_waypoint))

    samples = [sample(physics, runner.state)]
    actions, rewards, terms = [], [], {name: [] for name in REWARD_TERMS}
    end_step = np.full(num_envs, -1)
    outcome = np.full(num_envs, "timeout", dtype=object)
    if on_step is not None:
        on_step(0, env)
    step = 0
    while np.any(end_step < 0):
        action = np.asarray(pilot.act(observation, physics, step * config.control_dt_s),
                            dtype=np.float64)
        result = runner.step(action)
        step += 1
        physics = runner.physics_state
        observation = result.observation
        samples.append(sample(physics, result.state))
        actions.append(action)
        rewards.append(np.asarray(result.reward))
        for name in REWARD_TERMS:
            terms[name].append(np.asarray(result.scaled_terms[name]))
        ended = (result.termination.terminated | result.termination.truncated) & (end_step < 0)
        for index in np.flatnonzero(ended):  # only the runs that end at this step
            end_step[index] = step
            outcome[index] = _outcome(result.termination, index)
        if on_step is not None:
            on_step(step, env)
        if max_steps is not None and step >= max_steps:
            outcome[end_step < 0] = "stopped"
            end_step[end_step < 0] = step

    def stacked(key):
        return np.stack([s[key] for s in samples], axis=1)

    return FlightLog(
        track=track.name,
        pilot=pilot.name,
        control_dt_s=config.control_dt_s,
        collision_radius_m=float(world.platform.collision_radius_m),
        waypoint_count=int(track.num_waypoints),
        seeds=seeds,
        time_s=np.arange(step + 1) * config.control_dt_s,
        position_m=stacked("position"),
        velocity_mps=stacked("velocity"),
        quaternion=stacked("quaternion"),
        body_rates_radps=stacked("rates"),
        thrust_n=stacked("thrust"),
        sdf_m=stacked("sdf"),
        waypoints_passed=stacked("passed"),
        actions=np.stack(actions, axis=1),
        reward=np.stack(rewards, axis=1),
        reward_terms={name: np.stack(values, axis=1) for name, values in terms.items()},
        end_step=end_step,
        outcome=outcome.astype(str),
    )
