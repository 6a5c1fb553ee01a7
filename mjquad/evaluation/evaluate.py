"""`evaluate`: fly a pilot (policy file or baseline) on a track N times and summarize the runs."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from mjquad.evaluation.metrics import EvaluationSummary, RunResult, run_results, summarize
from mjquad.evaluation.pilots import Pilot, evaluation_config, load_pilot, pilot_platform
from mjquad.evaluation.rollout import FlightLog, fly
from mjquad.task.config import TaskConfig
from mjquad.world.tracks import load_track


class OtherTrackWarning(UserWarning):
    """A policy is flown on a track other than the one(s) it was trained on."""


def trained_tracks(pilot) -> list[str]:
    """The track names a policy's metadata records ("track" of a population run, "tracks" of a
    single run); empty for baselines and policies that record none."""
    metadata = getattr(getattr(pilot, "policy", None), "metadata", None) or {}
    if metadata.get("track"):
        return [str(metadata["track"])]
    return [str(name) for name in metadata.get("tracks") or []]


def warn_if_trained_elsewhere(pilot, track_name: str) -> None:
    """One-line warning when the pilot's recorded training tracks do not include `track_name`."""
    tracks = trained_tracks(pilot)
    if tracks and track_name not in tracks:
        warnings.warn(f"{pilot.policy.source}: field 'metadata.track' = {', '.join(tracks)}: the policy was "
                      f"trained on another track than {track_name}", OtherTrackWarning, stacklevel=3)


@dataclass
class Evaluation:
    summary: EvaluationSummary
    runs: list[RunResult]
    log: FlightLog


def evaluate(pilot: Pilot | str, track: str, runs: int = 30, seed: int = 0,
             config: TaskConfig | None = None, nthread: int = 0,
             method: str | None = None, overrides: dict | None = None) -> Evaluation:
    """Fly `runs` episodes of `pilot` from the start of `track` (a shipped name or a .yaml path).

    pilot: a Pilot or a spec for load_pilot (baseline name or policy file), flown with its own
    task and platform where its file stores them; config: the base task config of a pilot that
    stores none; overrides: TaskConfig fields set on top for any pilot (eval mode and the
    pilot's observation are set too, see mjquad.evaluation.pilots.evaluation_config); nthread:
    mujoco.batch threads (0: all CPUs). Deterministic for a seed: run i uses seed + i.
    """
    from mjquad.backends.mujoco_cpu import MjQuadVectorEnv

    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    pilot = load_pilot(pilot) if isinstance(pilot, str) else pilot
    task_config = evaluation_config(pilot, config, **(overrides or {}))
    platform = pilot_platform(pilot)
    parsed = load_track(track, platform)
    warn_if_trained_elsewhere(pilot, parsed.name)
    env = MjQuadVectorEnv([str(track)], runs, task_config, nthread=nthread, platform=platform)
    try:
        log = fly(env, pilot, parsed, seed=seed)
    finally:
        env.close()
    results = run_results(log)
    return Evaluation(summarize(results, parsed.name, method or pilot.name, seed), results, log)
