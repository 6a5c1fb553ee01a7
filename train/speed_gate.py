"""The success-gated speed curriculum (ours; a deviation from the thesis's step-driven one).

The thesis raises the speed limit v_max at fixed fractions of training. A track whose turns the
policy cannot yet fly at the current limit then gets the next, higher one all the same: on
forest_3 and office_3 the SB3 `-v1` runs were at a training success of 0.10 and 0.02 over the 8
updates before the limit left 5 m/s (forest_0 and forest_1, which learned, were at 0.31 and
0.32), and they learned speed but never the braking into their turns. Here a stage change that
the steps call for waits until the training episodes of the last `window_updates` updates at the
current stage succeeded at least `min_success` of the time. The gate never moves a stage earlier
than the steps do.

With `fallback_success` > 0 it also steps back: a stage whose window succeeded less than that is
left for the one below, which becomes the run's top stage for good. Trained on at 20 m/s, the
gated forest_3 run lost the turn it had learned (training success 0.17-0.21 against 0.3 at the
stage change); the fallback keeps a run at the fastest limit whose success holds.

The gate is a function of the logged (env steps, successes, episodes) of each update, so a
resumed run rebuilds it by replaying its progress.csv (`replay_progress_csv`).
"""

from __future__ import annotations

import csv
from collections import deque
from pathlib import Path

import numpy as np

from mjquad.task.curriculum import stage_index, training_progress

SUCCESS_COLUMN = "episode/success"
COUNT_COLUMN = "episode/count"


class SuccessGatedCurriculum:
    """The training progress the environments get, held at the current stage's start until the
    stage's recent training success reaches `min_success`, and stepped back a stage (for good)
    where it falls below `fallback_success`."""

    def __init__(self, schedule, min_success: float, window_updates: int,
                 fallback_success: float = 0.0):
        # SB3Config checks the settings (speed_gate_success, speed_gate_window, speed_gate_fallback).
        self.schedule = tuple(tuple(entry) for entry in schedule)
        self.min_success = float(min_success)
        self.fallback_success = float(fallback_success)
        self.stage = 0
        self.top_stage = len(self.schedule) - 1  # lowered by a fallback, never raised again
        self._window = deque(maxlen=int(window_updates))

    @property
    def speed_limit_mps(self) -> float:
        return float(self.schedule[self.stage][1])

    def window_success(self) -> float | None:
        """Success rate over the full window of updates at the current stage (None until full)."""
        if len(self._window) < self._window.maxlen:
            return None
        episodes = sum(count for _, count in self._window)
        return sum(successes for successes, _ in self._window) / episodes if episodes else 0.0

    def update(self, step_progress: float, successes: float, episodes: float) -> float:
        """Record one update's finished episodes (`successes` of `episodes`); return the progress
        for the next rollout: `step_progress` while the steps are within the current stage, the
        current stage's start while a later stage waits for the gate or lies above the top stage
        that a fallback left."""
        self._window.append((float(successes), float(episodes)))
        wanted = min(int(stage_index(self.schedule, step_progress)), self.top_stage)
        success = self.window_success()
        if success is not None and self.stage > 0 and success < self.fallback_success:
            self.stage -= 1  # this limit loses what the one below had earned
            self.top_stage = self.stage
            self._window.clear()
        elif wanted > self.stage and success is not None and success >= self.min_success:
            self.stage += 1  # one stage at a time: each is earned at its own limit
            self._window.clear()
        return self.progress(step_progress)

    def progress(self, step_progress: float) -> float:
        """The progress the environments get at `step_progress` in the current stage: the steps'
        own within it, else the stage's start (so v_max stays the stage's)."""
        if int(stage_index(self.schedule, step_progress)) == self.stage:
            return float(step_progress)
        return float(self.schedule[self.stage][0])

    def update_from_scalars(self, env_steps: int, total_steps: int, scalars: dict) -> float:
        """update() from one row of the trainer's scalars (episode/success is the mean over
        episode/count finished episodes; no episode finished: neither is there)."""
        episodes = float(scalars.get(COUNT_COLUMN) or 0.0)
        success = scalars.get(SUCCESS_COLUMN)
        successes = float(success) * episodes if episodes and success is not None and np.isfinite(success) else 0.0
        return self.update(float(training_progress(env_steps, total_steps)), successes, episodes)

    def replay_progress_csv(self, path, total_steps: int, until_steps: int) -> float:
        """Rebuild the gate from a run's progress.csv rows up to `until_steps` (the checkpoint a
        resume starts from); returns the progress for the next rollout. Without the log the gate
        cannot be rebuilt: starting it again at the first stage would drop a resumed run's limit."""
        progress = 0.0
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: the speed gate (speed_gate_success) of a resumed run is "
                                    "rebuilt from this log, which is missing")
        with open(path, newline="", encoding="utf-8") as log:
            for row in csv.DictReader(log):
                steps = int(row["env_steps"])
                if steps > until_steps:
                    break
                scalars = {name: float(row[name]) for name in (SUCCESS_COLUMN, COUNT_COLUMN) if row.get(name)}
                progress = self.update_from_scalars(steps, total_steps, scalars)
        return progress
