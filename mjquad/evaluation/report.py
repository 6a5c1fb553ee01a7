"""Evaluation results as CSV, JSON and Markdown."""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

from mjquad.evaluation.metrics import EvaluationSummary, RunResult

SUMMARY_COLUMNS = (
    ("track", "track", "{}"),
    ("method", "method", "{}"),
    ("runs", "runs", "{}"),
    ("success_rate", "success", "{:.0%}"),
    ("best_time_s", "best time [s]", "{:.2f}"),
    ("mean_time_s", "mean time [s]", "{:.2f}"),
    ("mean_speed_mps", "mean speed [m/s]", "{:.2f}"),
    ("max_speed_mps", "max speed [m/s]", "{:.2f}"),
    ("min_clearance_m", "min clearance [m]", "{:.3f}"),
    ("mean_waypoints_passed", "waypoints", "{:.1f}"),
)


def _cell(value, fmt: str) -> str:
    return "–" if value is None else fmt.format(value)


def markdown_summary(summaries: list[EvaluationSummary]) -> str:
    """A Markdown table, one row per summary."""
    header = "| " + " | ".join(title for _, title, _ in SUMMARY_COLUMNS) + " |"
    rule = "|" + "|".join(" --- " for _ in SUMMARY_COLUMNS) + "|"
    rows = []
    for summary in summaries:
        cells = [_cell(getattr(summary, key), fmt) for key, _, fmt in SUMMARY_COLUMNS]
        cells[-1] += f" / {summary.waypoint_count}"
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join([header, rule] + rows) + "\n"


def crash_lines(summary: EvaluationSummary) -> list[str]:
    """One line per failed run: outcome, place and time."""
    return [f"{outcome} at ({x:.2f}, {y:.2f}, {z:.2f}) m, t = {time_s:.2f} s"
            for outcome, (x, y, z), time_s in summary.crashes]


def write_runs_csv(path, runs: list[RunResult]) -> Path:
    return write_csv(path, [run.as_row() for run in runs])


def write_csv(path, rows: list[dict]) -> Path:
    """Rows of equal keys as a CSV file with a header (its folder made if missing)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return path


def write_json(path, summary: EvaluationSummary, runs: list[RunResult]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    document = {"summary": asdict(summary), "runs": [asdict(run) for run in runs]}
    path.write_text(json.dumps(document, indent=2) + "\n")
    return path


def write_evaluation(out_dir, summary: EvaluationSummary, runs: list[RunResult]) -> dict:
    """runs.csv, evaluation.json and summary.md in out_dir; returns their paths by kind."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    markdown = out_dir / "summary.md"
    text = markdown_summary([summary])
    crashes = crash_lines(summary)
    if crashes:
        text += "\nFailed runs:\n\n" + "".join(f"- {line}\n" for line in crashes)
    markdown.write_text(text)
    return {"csv": write_runs_csv(out_dir / "runs.csv", runs),
            "json": write_json(out_dir / "evaluation.json", summary, runs),
            "markdown": markdown}
