"""Figures of flights and comparisons (matplotlib, Agg backend: no display needed).

flight_figure: top view (x-y) and side view (x-z) of the trajectory coloured by
speed, with the waypoints, the guiding path and the obstacles (SDF slice at the flight height);
below it the telemetry: speed, body rates, collective thrust and the cumulative reward terms.
comparison_figure: best flight time per track and method as grouped bars.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from mjquad.evaluation.rollout import FlightLog  # noqa: E402


def _save(figure, output_path, dpi: int) -> Path:
    """Write `figure` to `output_path` (its folder made if missing) and free it."""
    output_path = Path(output_path)
    output_path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(output_path, dpi=dpi)
    plt.close(figure)
    return output_path


def _speed_line(axis, xy, speed, norm):
    segments = np.stack([xy[:-1], xy[1:]], axis=1)  # (T, 2, 2)
    lines = LineCollection(segments, cmap="viridis", norm=norm, linewidths=2)
    lines.set_array(0.5 * (speed[:-1] + speed[1:]))
    axis.add_collection(lines)
    return lines


def _obstacle_slice(axis, sdf_grid, height_m: float):
    """Filled region where SDF < 0 at the given height (top view)."""
    values = np.asarray(sdf_grid.values, dtype=np.float32)
    k = int(np.clip(round((height_m - sdf_grid.origin[2]) / sdf_grid.spacing_m), 0,
                    values.shape[2] - 1))
    xs = sdf_grid.origin[0] + sdf_grid.spacing_m * np.arange(values.shape[0])
    ys = sdf_grid.origin[1] + sdf_grid.spacing_m * np.arange(values.shape[1])
    axis.contourf(xs, ys, values[:, :, k].T, levels=[-1e3, 0.0], colors=["0.55"])


def flight_figure(log: FlightLog, track, output_path, run: int = 0, sdf_grid=None) -> Path:
    """Write the trajectory + telemetry figure of one run of `log` to a PNG; returns the path."""
    end = int(log.end_step[run]) + 1
    position = log.position_m[run, :end]  # (T, 3)
    speed = np.linalg.norm(log.velocity_mps[run, :end], axis=-1)
    time_s = log.time_s[:end]
    norm = plt.Normalize(0.0, max(float(speed.max()), 1e-3))
    path = np.asarray(track.guiding_path)
    waypoints = np.asarray(track.waypoint_positions)

    figure = plt.figure(figsize=(13, 10), constrained_layout=True)
    grid = figure.add_gridspec(3, 2, height_ratios=(1.3, 1, 1))
    top, side = figure.add_subplot(grid[0, 0]), figure.add_subplot(grid[0, 1])
    if sdf_grid is not None:
        _obstacle_slice(top, sdf_grid, float(np.median(position[:, 2])))
    for axis, (i, j), name in ((top, (0, 1), "top view"), (side, (0, 2), "side view")):
        axis.plot(path[:, i], path[:, j], "k--", linewidth=1, label="guiding path")
        lines = _speed_line(axis, position[:, [i, j]], speed, norm)
        axis.scatter(waypoints[:, i], waypoints[:, j], marker="s", s=50, facecolors="none",
                     edgecolors="tab:blue", label="waypoints", zorder=3)
        axis.plot(*position[-1, [i, j]], "rx" if log.outcome[run] != "success" else "g*",
                  markersize=10, label=f"end: {log.outcome[run]}")
        axis.set_xlabel("x [m]")
        axis.set_ylabel("y [m]" if j == 1 else "z [m]")
        axis.set_title(f"{log.track}, {log.pilot}: {name}")
        axis.autoscale()
        axis.set_aspect("equal" if j == 1 else "auto")
    top.legend(loc="best", fontsize=8)
    figure.colorbar(lines, ax=[top, side], label="speed [m/s]", shrink=0.8)

    panels = [figure.add_subplot(grid[r, c]) for r in (1, 2) for c in (0, 1)]
    panels[0].plot(time_s, speed)
    panels[0].set_ylabel("speed [m/s]")
    rates = log.body_rates_radps[run, :end]
    for axis_index, label in enumerate("xyz"):
        panels[1].plot(time_s, rates[:, axis_index], label=f"ω{label}")
    panels[1].set_ylabel("body rates [rad/s]")
    panels[1].legend(fontsize=8)
    panels[2].plot(time_s, log.thrust_n[run, :end])
    panels[2].set_ylabel("collective thrust [N]")
    step_times = time_s[1:]
    for name, values in log.reward_terms.items():
        panels[3].plot(step_times, np.cumsum(values[run, :end - 1]), label=name)
    panels[3].set_ylabel("cumulative reward terms")
    panels[3].legend(fontsize=7, ncol=2)
    for axis in panels:
        axis.set_xlabel("time [s]")
        axis.grid(alpha=0.3)
    return _save(figure, output_path, dpi=90)


def comparison_figure(comparison, output_path) -> Path:
    """Grouped bars of the best flight time per track (ours, measured) and thesis reference dots."""
    from mjquad.evaluation.compare import thesis_row

    tracks, methods = comparison.tracks, comparison.methods
    figure, axis = plt.subplots(figsize=(max(8, 1.1 * len(tracks)), 4.5), constrained_layout=True)
    width = 0.8 / max(len(methods), 1)
    x = np.arange(len(tracks))
    for index, method in enumerate(methods):
        times = [getattr(comparison.results[(t, method)], "best_time_s", None) for t in tracks]
        heights = np.array([np.nan if v is None else v for v in times], dtype=float)
        axis.bar(x - 0.4 + (index + 0.5) * width, heights, width, label=f"{method} (mjquad)")
    thesis_ours = [thesis_row(t)[3] if thesis_row(t) else np.nan for t in tracks]
    axis.plot(x, thesis_ours, "k_", markersize=18, label="thesis policy (thesis tracks)")
    axis.set_xticks(x, tracks, rotation=30, ha="right")
    axis.set_ylabel("best flight time [s]")
    axis.legend(fontsize=8)
    axis.grid(axis="y", alpha=0.3)
    return _save(figure, output_path, dpi=90)


def speed_terms_figure(rows, output_path) -> Path:
    """Reward per second of clear straight flight against speed, one panel per (over-speed
    shape, v_max) of `rows` (mjquad.evaluation.speed_study.reward_per_second rows)."""
    from mjquad.task.reward import REWARD_TERMS

    groups = sorted({(row["over_speed"], row["v_max_mps"]) for row in rows}, key=str)
    figure, axes = plt.subplots(1, len(groups), figsize=(5 * len(groups), 4), squeeze=False)
    for axis, (shape, v_max) in zip(axes[0], groups):
        chosen = [row for row in rows if (row["over_speed"], row["v_max_mps"]) == (shape, v_max)]
        speeds = [row["speed_mps"] for row in chosen]
        for name in REWARD_TERMS:
            values = [row[f"{name}/s"] for row in chosen]
            if any(abs(value) > 1e-6 for value in values):
                axis.plot(speeds, values, marker="o", label=name)
        axis.plot(speeds, [row["total/s"] for row in chosen], "k--", marker="s", label="total")
        axis.axvline(v_max, color="grey", lw=0.8)
        axis.set_title(f"{shape}, v_max = {v_max:g} m/s")
        axis.set_xlabel("speed [m/s]")
        axis.set_ylabel("reward per second")
        axis.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    figure.tight_layout()
    return _save(figure, output_path, dpi=110)


def robustness_figure(rows, output_path) -> Path:
    """Success rate, mean speed and min clearance against the perturbation, one panel per axis
    of `rows` (mjquad.evaluation.robustness.robustness_rows)."""
    axes_names = list(dict.fromkeys(row["axis"] for row in rows))
    columns = min(len(axes_names), 4)  # rows of four panels: eleven axes in one row are unreadable
    lines = -(-len(axes_names) // columns)
    figure, grid = plt.subplots(lines, columns, figsize=(4 * columns, 3.6 * lines),
                                squeeze=False)
    for unused in grid.flat[len(axes_names):]:
        unused.set_visible(False)
    panels = grid.reshape(1, -1)
    for panel, name in zip(panels[0], axes_names):
        chosen = [row for row in rows if row["axis"] == name]
        values = [row["value"] for row in chosen]
        panel.plot(values, [row["success_rate"] for row in chosen], "k-o", label="success rate")
        panel.set_ylim(-0.05, 1.05)
        panel.set_xlabel(f"{name} [{chosen[0]['unit']}]")
        panel.set_ylabel("success rate")
        panel.grid(alpha=0.3)
        other = panel.twinx()
        other.plot(values, [row["mean_speed_mps"] for row in chosen], "C0-s",
                   label="mean speed [m/s]")
        other.plot(values, [row["min_clearance_m"] * 10.0 for row in chosen], "C1-^",
                   label="min clearance [dm]")
        other.set_ylabel("m/s, dm")
        if panel is panels[0][0]:
            handles = panel.get_lines() + other.get_lines()
            panel.legend(handles, [line.get_label() for line in handles], fontsize=8,
                         loc="lower left")
    figure.tight_layout()
    return _save(figure, output_path, dpi=100)


def success_against_speed_figure(rows, output_path) -> Path:
    """Success rate against mean speed (over all runs), one panel per evaluation set of `rows`
    (the rows of mjquad.evaluation.generalize.generalization_tables): a marker per policy, labelled with
    its name, and the time-scaled polynomial baseline (pilots polynomial@V) as one line."""
    sets = list(dict.fromkeys(row.evaluation_set for row in rows))
    figure, panels = plt.subplots(1, len(sets), figsize=(5.5 * len(sets), 4.2), squeeze=False)
    for panel, name in zip(panels[0], sets):
        chosen = [row for row in rows if row.evaluation_set == name]
        baseline = sorted((row for row in chosen if row.pilot.startswith("polynomial@")),
                          key=lambda row: row.mean_speed_mps)
        if baseline:
            panel.plot([row.mean_speed_mps for row in baseline],
                       [row.success_rate for row in baseline], "k--o",
                       label="polynomial, time-scaled")
        for index, row in enumerate(r for r in chosen if not r.pilot.startswith("polynomial@")):
            panel.plot([row.mean_speed_mps], [row.success_rate], "s", color=f"C{index % 10}",
                       label=row.pilot)
        panel.set_ylim(-0.05, 1.05)
        panel.set_xlim(left=0.0)
        panel.set_xlabel("mean speed [m/s]")
        panel.set_ylabel("success rate")
        panel.set_title(name, fontsize=9)
        panel.grid(alpha=0.3)
        panel.legend(fontsize=7, loc="lower left")
    figure.tight_layout()
    return _save(figure, output_path, dpi=100)
