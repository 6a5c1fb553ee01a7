"""`compare`: the thesis's Table 5.3 for our tracks — best of N runs and success rate per method.

Methods and where their pilots come from:
  polynomial   the baseline in mjquad.baselines (always available)
  min_time_rl  minimum-time RL (Penicka et al.): a policy trained with observation "privileged",
               file <policy dir>/<track>.privileged.npz
  no_depth     the ablation, our task without the depth observation: <track>.no_depth.npz
  ours         the perception-aware policy: <track>.npz
A method whose file is missing is reported as "not trained"; no number is ever filled in for it.
Custom sources: "name=PATTERN" with {track} in the pattern, e.g. "ours=runs/{track}/policy.npz".

The thesis's own numbers (Table 5.3: best of 30 flight times, taken there from other papers) are
listed beside ours as a separate, labelled column set. The thesis's tracks are not ours: the
rows share only a scene name and an index.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

from mjquad.evaluation.evaluate import evaluate
from mjquad.evaluation.metrics import EvaluationSummary
from mjquad.paths import policies_dir

# File name pattern of each trained method inside a policy folder.
POLICY_PATTERNS = {
    "min_time_rl": "{track}.privileged.npz",
    "no_depth": "{track}.no_depth.npz",
    "ours": "{track}.npz",
}
DEFAULT_METHODS = ("polynomial", "min_time_rl", "no_depth", "ours")
# The thesis's three scene families (Table 5.3) and our obstacle course, tracks 0-3 of each.
DEFAULT_TRACKS = tuple(f"{scene}_{i}" for scene in ("forest", "office", "racing", "obstacle_course")
                       for i in range(4))

# Thesis Table 5.3 (seed text lines ~506-530): best of 30 flight times in seconds.
THESIS_METHODS = ("Polynomial", "Sampling-based", "Minimum-time RL", "Perception-aware")
THESIS_TABLE_5_3 = {
    ("Forest", 0): (3.86, 0.96, 0.98, 1.30),
    ("Forest", 1): (3.43, 0.96, 1.00, 1.36),
    ("Forest", 2): (3.22, 0.96, 1.00, 1.46),
    ("Forest", 3): (5.25, 1.30, 1.28, 2.04),
    ("Office", 0): (7.34, 1.93, 1.62, 4.38),
    ("Office", 1): (6.49, 1.69, 1.64, 2.82),
    ("Office", 2): (6.38, 1.93, 1.56, 2.48),
    ("Office", 3): (5.14, 1.58, 1.40, 2.30),
    ("Drone racing", 0): (5.79, 1.34, 1.20, 2.20),
    ("Drone racing", 1): (5.13, 1.36, 1.20, 2.58),
    ("Drone racing", 2): (4.94, 1.37, 1.38, 3.80),
    ("Drone racing", 3): (4.73, 1.57, 1.34, 2.28),
}
THESIS_SCENES = {"forest": "Forest", "office": "Office", "racing": "Drone racing"}


@dataclass(frozen=True)
class MethodSource:
    """Where a method's pilot comes from: a baseline name, or a policy path pattern."""

    name: str
    baseline: str | None = None
    pattern: str | None = None  # path with {track}

    def pilot_for(self, track: str, policy_dirs) -> str | None:
        """The pilot spec (baseline name or existing file) for a track, None if not trained."""
        if self.baseline is not None:
            return self.baseline
        if "/" in self.pattern or Path(self.pattern).is_absolute():
            candidates = [Path(self.pattern.format(track=track))]
        else:
            candidates = [Path(folder) / self.pattern.format(track=track) for folder in policy_dirs]
        return next((str(path) for path in candidates if path.is_file()), None)


def parse_method(text: str) -> MethodSource:
    """'polynomial', 'ours', 'name=PATTERN'. Raises ValueError for an unknown name."""
    from mjquad.baselines import BASELINES

    if "=" in text:
        name, pattern = text.split("=", 1)
        return MethodSource(name, pattern=pattern)
    if text in BASELINES:
        return MethodSource(text, baseline=text)
    if text in POLICY_PATTERNS:
        return MethodSource(text, pattern=POLICY_PATTERNS[text])
    known = sorted(set(BASELINES) | set(POLICY_PATTERNS))
    raise ValueError(f"unknown method '{text}'; known: {', '.join(known)} or NAME=PATTERN")


def thesis_row(track: str):
    """Thesis Table 5.3 times for the scene/index of a track name like 'forest_2', or None."""
    scene, _, index = track.rpartition("_")
    if scene not in THESIS_SCENES or not index.isdigit():
        return None
    return THESIS_TABLE_5_3.get((THESIS_SCENES[scene], int(index)))


@dataclass
class Comparison:
    tracks: list
    methods: list  # method names
    results: dict  # (track, method) -> EvaluationSummary or None (not trained)


def compare(tracks, methods=DEFAULT_METHODS, runs: int = 30, seed: int = 0, policy_dirs=None,
            nthread: int = 0, progress=None) -> Comparison:
    """Evaluate every method on every track. progress(track, method, summary or None)."""
    sources = [parse_method(m) if isinstance(m, str) else m for m in methods]
    folders = list(policy_dirs) if policy_dirs else []
    try:
        folders.append(policies_dir())
    except FileNotFoundError:  # no shipped policies folder
        pass
    results = {}
    for track in tracks:
        for source in sources:
            spec = source.pilot_for(track, folders)
            summary = (None if spec is None else
                       evaluate(spec, track, runs=runs, seed=seed, nthread=nthread,
                                method=source.name).summary)
            results[(track, source.name)] = summary
            if progress is not None:
                progress(track, source.name, summary)
    return Comparison(list(tracks), [s.name for s in sources], results)


def _best(summary: EvaluationSummary | None) -> str:
    if summary is None:
        return "not trained"
    return "–" if summary.best_time_s is None else f"{summary.best_time_s:.2f}"


def _success(summary: EvaluationSummary | None) -> str:
    return "not trained" if summary is None else f"{summary.success_rate:.0%}"


def table_rows(comparison: Comparison) -> tuple[list, list]:
    """(header, rows) of the table: scene, track, per method best [s] and success, thesis times."""
    header = ["scene", "track"]
    for method in comparison.methods:
        header += [f"{method} best [s]", f"{method} success"]
    header += [f"thesis {name} [s]" for name in THESIS_METHODS]
    rows = []
    for track in comparison.tracks:
        scene = track.rpartition("_")[0] or track
        row = [scene, track]
        for method in comparison.methods:
            summary = comparison.results[(track, method)]
            row += [_best(summary), _success(summary)]
        thesis = thesis_row(track)
        row += [f"{t:.2f}" for t in thesis] if thesis else ["–"] * len(THESIS_METHODS)
        rows.append(row)
    return header, rows


def markdown_table(comparison: Comparison, runs: int) -> str:
    header, rows = table_rows(comparison)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    note = (f"\nmjquad columns: best flight time of {runs} runs (start to last waypoint) and "
            "success rate, measured in mjquad. Thesis columns: Table 5.3 of the thesis (best of "
            "30; taken there from other papers) on the thesis's tracks, which are not ours — for "
            "reference only.\n")
    return "\n".join(lines) + "\n" + note


def write_csv(path, comparison: Comparison) -> Path:
    header, rows = table_rows(comparison)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        writer.writerows(rows)
    return path
