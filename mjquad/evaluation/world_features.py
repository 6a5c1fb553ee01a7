"""Success on unseen procedural worlds by what the worlds are like (`mjquad generalize
--by-feature`): where a generalizing policy fails, and where it does not.

`world_features` describes one drawn variant (a forest of mjquad.scene.random_forest or a mixed
world of mjquad.scene.random_mixed) by numbers read off the variant itself, never off its
description text: its drawn trunk density and obstacle counts, its track's waypoints, sharpest
turn, height span, guiding-path length and start heading, for the mixed worlds whether it has
gates and a ceiling, and for the forests their drawn minimum gap between trunks.
`success_by_feature` splits the runs flown on those worlds by each feature: a yes/no feature
into its two groups, a numeric one into terciles of the worlds' values
(the worlds at or below the first tercile, up to the second, above it; worlds of equal value stay
in one group, so a group may be empty and is then left out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjquad.evaluation.metrics import RunResult
from mjquad.scene.random_mixed import MixedVariant
from mjquad.track.geometry import path_arrays, path_length, turn_angles_rad


@dataclass(frozen=True)
class FeatureRow:
    """The runs of one pilot on the worlds of one group of one feature."""

    pilot: str
    feature: str
    group: str  # "yes" / "no", or the range of the group's values, e.g. "0.00858–0.033"
    worlds: int
    runs: int
    success_rate: float
    mean_speed_mps: float  # over all runs of the group


def world_features(variant) -> dict:
    """Feature name -> value (float or bool) of one procedural variant (ForestVariant or
    MixedVariant)."""
    track = variant.track
    points = np.vstack([track.start_position[None], track.waypoint_positions])
    turns_deg = np.degrees(turn_angles_rad(points)) if len(points) > 2 else np.zeros(1)
    features = {
        "trunk density [1/m²]": float(variant.density_per_m2),
        "waypoints": float(len(track.waypoint_positions)),
        "sharpest turn [deg]": float(turns_deg.max()),
        "height span [m]": float(np.ptp(points[:, 2])),
        "guiding path length [m]": float(path_length(path_arrays(track.guiding_path))),
        "start heading [deg]": math.degrees(track.start_yaw_rad) % 360.0,
    }
    if isinstance(variant, MixedVariant):
        features["trunks"] = float(len(variant.obstacles.capsule_radius_m))
        features["boxes"] = float(len(variant.obstacles.box_yaw_rad))
        features["gates"] = len(variant.gate_waypoints) > 0
        features["ceiling"] = variant.obstacles.ceiling_m is not None
    else:
        features["trunks"] = float(len(variant.trunk_radius_m))
        features["minimum gap [m]"] = float(variant.min_gap_m)
    return features


def _groups(values: np.ndarray):
    """(label, mask over the worlds) of each non-empty group of one feature's world values."""
    if values.dtype == bool:
        return [(label, mask) for label, mask in (("yes", values), ("no", ~values)) if mask.any()]
    low, high = np.quantile(values, [1.0 / 3.0, 2.0 / 3.0])
    masks = (values <= low, (values > low) & (values <= high), values > high)
    return [(_range_label(values[mask]), mask) for mask in masks if mask.any()]


def _range_label(values: np.ndarray) -> str:
    first, last = f"{values.min():.3g}", f"{values.max():.3g}"
    return first if first == last else f"{first}–{last}"


def success_by_feature(pilot: str, runs: list[RunResult], features: list[dict],
                       runs_per_world: int) -> list[FeatureRow]:
    """FeatureRows of `runs`, flown runs_per_world at a time on each world in order (run i on
    world i // runs_per_world, as mjquad.evaluation.generalize.evaluate_unseen_forests flies
    them), by every feature of `features` (world_features of each world, in the same order)."""
    if len(runs) != len(features) * runs_per_world:
        raise ValueError(f"{len(runs)} runs do not fill {len(features)} worlds × "
                         f"{runs_per_world} runs")
    success = np.array([run.success for run in runs]).reshape(len(features), runs_per_world)
    speed = np.array([run.mean_speed_mps for run in runs]).reshape(len(features), runs_per_world)
    rows = []
    for name in features[0]:
        values = np.array([world[name] for world in features])
        for label, mask in _groups(values):
            rows.append(FeatureRow(pilot=pilot, feature=name, group=label,
                                   worlds=int(mask.sum()), runs=int(mask.sum()) * runs_per_world,
                                   success_rate=float(success[mask].mean()),
                                   mean_speed_mps=float(speed[mask].mean())))
    return rows


def markdown_feature_rows(rows: list[FeatureRow]) -> str:
    header = "| pilot | feature | group | worlds | runs | success | mean speed [m/s] |"
    lines = [header, "|" + "|".join(" --- " for _ in range(7)) + "|"]
    for row in rows:
        lines.append(f"| {row.pilot} | {row.feature} | {row.group} | {row.worlds} | {row.runs} "
                     f"| {row.success_rate:.0%} | {row.mean_speed_mps:.2f} |")
    return "\n".join(lines) + "\n"
