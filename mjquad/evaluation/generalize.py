"""Generalization: fly pilots in procedural forests and on tracks they were not trained on.

`evaluate_unseen_forests` draws `num_forests` forest-and-track variants from held-out seeds
(mjquad.world.forest_random.HELD_OUT_FIRST_SEED on: no training bank of the default size reaches
them) and flies `runs` episodes on each from its start, all forests at once in one CPU vector
environment whose environment i is pinned to its variant. Every run counts once; the summary's
`waypoint_count` is the mean count over the forests (they have 2 to 6 waypoints each).

`generalization_tables` puts several pilots side by side: one row per pilot (e.g. one policy
snapshot per speed-curriculum stage) with success rate, mean speed and the share of waypoints
passed, on the unseen forests and on any named tracks (the forest set's eval tracks, other
scenes as unknown environments), and on request splits the unseen runs by what the worlds are
like (mjquad.evaluation.world_features).
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mjquad.evaluation.evaluate import Evaluation, evaluate
from mjquad.evaluation.metrics import RunResult, run_results, summarize
from mjquad.evaluation.pilots import (Pilot, PolicyPilot, evaluation_config, load_pilot,
                                      pilot_platform, policy_training_progress,
                                      stored_task_config)
from mjquad.evaluation.report import write_csv
from mjquad.evaluation.rollout import fly
from mjquad.evaluation.world_features import (FeatureRow, markdown_feature_rows, success_by_feature,
                                             world_features)
from mjquad.scene.random_forest import ForestDistribution, sample_forest_variants
from mjquad.task.config import TaskConfig
from mjquad.world import mixed_random
from mjquad.world.forest_random import HELD_OUT_FIRST_SEED, variants_world
from mjquad.world.specs import SPECS

# Procedural families a pilot can be flown in (mjquad generalize --family): their scene name
# (the label of the evaluation set). Both keep seeds from HELD_OUT_FIRST_SEED on out of training.
FAMILIES = {spec.family: spec.scene for spec in SPECS.values() if spec.is_procedural}
assert mixed_random.HELD_OUT_FIRST_SEED == HELD_OUT_FIRST_SEED
# the evaluated set's name, where not the scene's
SET_NAMES = {"MixedTurns": "mixed_turns", "MixedIndoor": "mixed_indoor",
             "MixedHallways": "mixed_hallways"}


def evaluate_unseen_forests(pilot: Pilot | str, num_forests: int = 100, runs: int = 1,
                            first_seed: int = HELD_OUT_FIRST_SEED, seed: int = 0,
                            config: TaskConfig | None = None,
                            distribution: ForestDistribution = ForestDistribution(),
                            nthread: int = 0, processes: int | None = None,
                            family: str = "ForestRandom", variants=None) -> Evaluation:
    """`runs` episodes on each of the forests of seeds first_seed .. + num_forests - 1.

    variants: those forests when the caller has drawn them already (unseen_variants of the
    same arguments); None: drawn here.

    family: "ForestRandom" (the forests of `distribution`), "MixedRandom" (the mixed worlds
    of mjquad.scene.random_mixed), "MixedTurns" (its TURNING distribution), "MixedIndoor"
    (its INDOOR one) or "MixedHallways" (HALLWAYS); `distribution` is
    used by ForestRandom alone. Each is drawn for the
    pilot's platform (mjquad.evaluation.pilots.pilot_platform: a policy's own), whose collision
    radius the tracks' clearances build on.

    Run r of forest f is seeded seed + f * runs + r (its drag draw); the RunResults'
    waypoint_count is that forest's. Deterministic for the seeds. A policy flies all forests
    at once (environment f * runs + r of one vector env, pinned to its forest; the returned log
    is that env's); a baseline, which plans for one track, flies them one forest at a time (the
    returned log is the last forest's).
    """
    if num_forests < 1 or runs < 1:
        raise ValueError(f"num_forests and runs must be >= 1, got {num_forests} and {runs}")
    pilot = load_pilot(pilot) if isinstance(pilot, str) else pilot
    task_config = evaluation_config(pilot, config)
    platform = pilot_platform(pilot)
    if variants is None:
        variants = unseen_variants(pilot, num_forests, first_seed, distribution, processes,
                                   family)
    elif len(variants) != num_forests:
        raise ValueError(f"{len(variants)} variants given for num_forests = {num_forests}")
    if family in mixed_random.FAMILY_DISTRIBUTIONS:
        def build(chosen):
            return mixed_random.variants_world(chosen, task_config, platform,
                                               mixed_random.FAMILY_DISTRIBUTIONS[family])
    else:
        def build(chosen):
            return variants_world(chosen, task_config, platform, distribution)
    if isinstance(pilot, PolicyPilot):
        results, log = _fly_forests(pilot, variants, runs, seed, build, nthread)
    else:
        results = []
        for index, variant in enumerate(variants):
            flown, log = _fly_forests(pilot, [variant], runs, seed + index * runs, build,
                                      nthread)
            results += [dataclasses.replace(result, run=index * runs + result.run)
                        for result in flown]
    name = f"{SET_NAMES.get(family, FAMILIES[family])}[{first_seed}:{first_seed + num_forests}]"
    summary = summarize(results, name, pilot.name, seed)
    mean_count = float(np.mean([result.waypoint_count for result in results]))
    return Evaluation(dataclasses.replace(summary, waypoint_count=mean_count), results, log)


def unseen_variants(pilot: Pilot, num_forests: int, first_seed: int = HELD_OUT_FIRST_SEED,
                    distribution: ForestDistribution = ForestDistribution(),
                    processes: int | None = None, family: str = "ForestRandom") -> list:
    """The variants that evaluate_unseen_forests flies (the same arguments): those of seeds
    first_seed .. + num_forests - 1, drawn (or read from the cache) for the pilot's platform."""
    if family not in FAMILIES:
        raise ValueError(f"unknown procedural family '{family}'; families: {list(FAMILIES)}")
    seeds = range(int(first_seed), int(first_seed) + int(num_forests))
    radius_m = pilot_platform(pilot).collision_radius_m
    if family in mixed_random.FAMILY_DISTRIBUTIONS:
        return mixed_random.sample_mixed_variants(seeds, mixed_random.FAMILY_DISTRIBUTIONS[family],
                                                  processes, radius_m)
    return sample_forest_variants(seeds, distribution, processes, radius_m)


def _fly_forests(pilot, variants, runs, seed, build, nthread):
    """Fly `runs` episodes on each variant in one vector env (world: build(variants));
    (RunResults, FlightLog)."""
    from mjquad.backends.mujoco_cpu import MjQuadVectorEnv

    world = build(variants)
    forest_of_env = np.repeat(np.arange(len(variants)), runs)
    env = MjQuadVectorEnv((), len(forest_of_env), nthread=nthread, world=world)
    try:
        env.runner.pin_tracks(forest_of_env)
        log = fly(env, pilot, variants[0].track, seed=seed)
    finally:
        env.close()
    counts = np.asarray(world.bank.waypoint_count)[forest_of_env]
    return [dataclasses.replace(result, waypoint_count=int(count))
            for result, count in zip(run_results(log), counts)], log


@dataclass(frozen=True)
class GeneralizationRow:
    """One pilot on one evaluation set."""

    pilot: str
    trained_speed_limit_mps: float | None  # v_max of the curriculum stage it was exported in
    evaluation_set: str
    runs: int
    success_rate: float
    mean_speed_mps: float  # over all runs
    mean_speed_success_mps: float | None  # over the successful runs
    waypoint_share: float  # waypoints passed / waypoints, over all runs
    mean_time_s: float | None


def _row(pilot_name, speed_limit, set_name, results: list[RunResult]) -> GeneralizationRow:
    summary = summarize(results, set_name, pilot_name, seed=0)  # rates, speeds, times
    successful = [r.mean_speed_mps for r in results if r.success]
    return GeneralizationRow(
        pilot=pilot_name, trained_speed_limit_mps=speed_limit, evaluation_set=set_name,
        runs=summary.runs, success_rate=summary.success_rate,
        mean_speed_mps=summary.mean_speed_mps,
        mean_speed_success_mps=float(np.mean(successful)) if successful else None,
        waypoint_share=float(np.sum([r.waypoints_passed for r in results])
                             / np.sum([r.waypoint_count for r in results])),
        mean_time_s=summary.mean_time_s)


def trained_speed_limit(pilot: Pilot) -> float | None:
    """v_max (m/s) of the speed curriculum at the training progress a policy was exported at
    (the speed limit it last trained with): its stored TaskConfig's schedule at its stored
    progress (mjquad.evaluation.pilots); None where the file records either not."""
    policy = pilot.policy if isinstance(pilot, PolicyPilot) else None
    if policy is None or "speed_limit_schedule" not in policy.env_config:
        return None
    progress = policy_training_progress(policy)
    if progress is None:
        return None
    return stored_task_config(policy).speed_limit_mps(progress)


@dataclass(frozen=True)
class GeneralizationTables:
    rows: list[GeneralizationRow]  # one per pilot and evaluation set
    # Each pilot's runs on the unseen variants by world feature (empty unless asked for).
    feature_rows: list[FeatureRow]


def generalization_tables(pilots, num_forests: int = 100, forest_runs: int = 1, tracks=(),
                          track_runs: int = 10, seed: int = 0, nthread: int = 0,
                          processes: int | None = None, family: str = "ForestRandom",
                          by_feature: bool = False) -> GeneralizationTables:
    """Rows for every pilot (spec or Pilot): the unseen variants of `family` (FAMILIES) first
    (none when num_forests is 0, e.g. to fly only the user's own tracks), then each track.
    by_feature: also split each pilot's unseen runs by the variants' features
    (mjquad.evaluation.world_features)."""
    rows, feature_rows = [], []
    for spec in pilots:
        pilot = load_pilot(spec) if isinstance(spec, str) else spec
        limit = trained_speed_limit(pilot)
        if num_forests > 0:
            variants = unseen_variants(pilot, num_forests, processes=processes, family=family)
            unseen = evaluate_unseen_forests(pilot, num_forests, forest_runs, seed=seed,
                                             nthread=nthread, family=family, variants=variants)
            rows.append(_row(pilot.name, limit, unseen.summary.track, unseen.runs))
            if by_feature:
                feature_rows += success_by_feature(pilot.name, unseen.runs,
                                                   [world_features(v) for v in variants],
                                                   forest_runs)
        for track in tracks:
            flown = evaluate(pilot, track, runs=track_runs, seed=seed, nthread=nthread)
            rows.append(_row(pilot.name, limit, str(track), flown.runs))
    return GeneralizationTables(rows, feature_rows)


def _fmt(value, pattern: str) -> str:
    return "–" if value is None else pattern.format(value)


def markdown_rows(rows: list[GeneralizationRow]) -> str:
    header = ("| pilot | trained v_max [m/s] | evaluated on | runs | success | mean speed [m/s] "
              "| mean speed, successful [m/s] | waypoints passed | mean time [s] |")
    rule = "|" + "|".join(" --- " for _ in range(9)) + "|"
    lines = [header, rule]
    for row in rows:
        lines.append(
            f"| {row.pilot} | {_fmt(row.trained_speed_limit_mps, '{:g}')} | {row.evaluation_set} "
            f"| {row.runs} | {row.success_rate:.0%} | {row.mean_speed_mps:.2f} "
            f"| {_fmt(row.mean_speed_success_mps, '{:.2f}')} | {row.waypoint_share:.0%} "
            f"| {_fmt(row.mean_time_s, '{:.2f}')} |")
    return "\n".join(lines) + "\n"


def write_generalization(folder, rows: list[GeneralizationRow],
                         feature_rows: list[FeatureRow] = ()) -> list[Path]:
    """generalization.md (the markdown_rows table) and generalization.csv in folder, and
    generalization_by_feature.md and .csv where there are feature rows."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    table = folder / "generalization.md"
    table.write_text(markdown_rows(rows))
    written = [table, write_csv(folder / "generalization.csv", [asdict(row) for row in rows])]
    if feature_rows:
        by_feature = folder / "generalization_by_feature.md"
        by_feature.write_text(markdown_feature_rows(feature_rows))
        written += [by_feature, write_csv(folder / "generalization_by_feature.csv",
                                          [asdict(row) for row in feature_rows])]
    return written
