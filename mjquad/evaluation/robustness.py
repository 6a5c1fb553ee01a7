"""Robustness of a pilot to perturbations that grow one axis at a time (`mjquad robustness`).

Each axis is one TaskConfig field of the sensor models, control latency or randomized dynamics
(mjquad.task.sensors, latency, dynamics_randomization), swept from 0 to its largest value; every
point is an `evaluate` of the same runs and seeds with that field set on top of the pilot's own
task (a policy's stored one), on the CPU. Where the pilot's task sets none of the axes, the
zero point is the same task for every axis, so it is flown once.

With `nominal`, every axis's field is first set to 0 (nominal_overrides): a policy trained with
randomized dynamics and sensor noise is then flown in the same conditions as its twin trained
without, instead of under its own training randomization on every other axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mjquad.evaluation.evaluate import evaluate
from mjquad.evaluation.pilots import evaluation_config, load_pilot


@dataclass(frozen=True)
class Axis:
    """One perturbation: `field` of TaskConfig swept from 0 to `max_value` (in `unit`);
    `to_field` turns a value in `unit` into the field's value."""

    name: str
    field: str
    unit: str
    max_value: float
    to_field: object = float


CONTROL_DT_MS = 10.0  # one control step of the task (TaskConfig.control_dt_s)


def _latency_steps(ms: float) -> int:
    return int(round(ms / CONTROL_DT_MS))


def _depth_rate_hz(period_ms: float):
    """The depth rate that renews the grid every `period_ms` (rounded to whole control steps,
    so that the rate divides the control rate); None (every step) at one step or less."""
    steps = int(round(period_ms / CONTROL_DT_MS))
    return None if steps <= 1 else 1000.0 / (CONTROL_DT_MS * steps)


def _fraction(percent: float) -> float:
    return percent / 100.0


AXES = (
    Axis("mass", "mass_randomization_fraction", "% (±)", 30.0, _fraction),
    Axis("latency", "control_latency_max_steps", "ms (max)", 40.0, _latency_steps),
    Axis("depth_noise", "depth_noise_std_fraction", "% std", 10.0, _fraction),
    Axis("velocity_noise", "velocity_noise_std_mps", "m/s std", 0.5),
    Axis("wind", "wind_force_max_n", "N (max)", 1.5),
    Axis("inertia", "inertia_randomization_fraction", "% (±)", 50.0, _fraction),
    Axis("thrust_coeff", "thrust_coeff_randomization_fraction", "% (±)", 20.0, _fraction),
    Axis("motor_tau", "motor_time_constant_randomization_fraction", "% (±)", 50.0, _fraction),
    Axis("depth_dropout", "depth_dropout_probability", "% of rays", 20.0, _fraction),
    Axis("depth_period", "depth_rate_hz", "ms held", 40.0, _depth_rate_hz),
    Axis("attitude_noise", "attitude_noise_std_rad", "deg std", 6.0, math.radians),
)
AXIS_NAMES = tuple(axis.name for axis in AXES)
COLUMNS = ("axis", "value", "unit", "field", "field_value", "success_rate", "mean_speed_mps",
           "min_clearance_m")


def axis_values(axis: Axis, points: int) -> list[float]:
    """`points` values from 0 to axis.max_value, evenly spaced (points >= 2)."""
    if points < 2:
        raise ValueError(f"points must be >= 2 (0 and the largest value), got {points}")
    return [float(v) for v in np.linspace(0.0, axis.max_value, points)]


def nominal_overrides() -> dict:
    """Every axis's TaskConfig field at its zero value (no sensor model, latency or randomized
    dynamics), whatever the axes swept."""
    return {axis.field: axis.to_field(0.0) for axis in AXES}


def robustness_rows(pilot, track: str, runs: int = 10, seed: int = 0, points: int = 3,
                    axes=AXES, nthread: int = 0, nominal: bool = False) -> list[dict]:
    """One row (COLUMNS) per axis and value: success rate, mean speed (m/s, mean over runs) and
    min clearance (m, min over runs) of `runs` runs of `pilot` on `track` seeded seed + i.
    `nominal`: each axis is swept from the nominal task (nominal_overrides), not from the
    pilot's own."""
    pilot = load_pilot(pilot) if isinstance(pilot, str) else pilot
    base_overrides = nominal_overrides() if nominal else {}
    flown = {}  # config -> summary: the zero point (and any repeat) is flown once
    rows = []
    for axis in axes:
        for value in axis_values(axis, points):
            field_value = axis.to_field(value)
            overrides = {**base_overrides, axis.field: field_value}
            config = evaluation_config(pilot, **overrides)
            if config not in flown:
                flown[config] = evaluate(pilot, track, runs=runs, seed=seed, nthread=nthread,
                                         overrides=overrides).summary
            summary = flown[config]
            rows.append({"axis": axis.name, "value": value, "unit": axis.unit,
                         "field": axis.field, "field_value": field_value,
                         "success_rate": summary.success_rate,
                         "mean_speed_mps": summary.mean_speed_mps,
                         "min_clearance_m": summary.min_clearance_m})
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table: one line per axis and value."""
    lines = ["| axis | value | success | mean speed (m/s) | min clearance (m) |",
             "| --- | --- | --- | --- | --- |"]
    for row in rows:
        lines.append(f"| {row['axis']} | {row['value']:g} {row['unit']} | "
                     f"{row['success_rate']:.0%} | {row['mean_speed_mps']:.2f} | "
                     f"{row['min_clearance_m']:.3f} |")
    return "\n".join(lines)
