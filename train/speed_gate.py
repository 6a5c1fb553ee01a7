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

An SB3 checkpoint stores the gate as it was (`GATE_FILE`, `save`/`restore`), so a resume that
changes --total-steps keeps it: the steps' own progress of each logged update depends on the
total the run had then. A checkpoint written before that file existed has the gate rebuilt by
replaying its progress.csv (`replay_progress_csv`) against the current total, which gives the
same gate only where the total is unchanged. (The JAX trainer keeps the gate in its TrainState.)

Its rules are array functions of a `GateState` (`initial_gate`, `gate_update`, `gated_progress`),
NumPy for SB3's `SuccessGatedCurriculum` and jax.numpy inside the JAX trainer's compiled update,
so both trainers gate alike.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from mjquad.fileio import atomic_write_text
from mjquad.task.curriculum import stage_index, training_progress

SUCCESS_COLUMN = "episode/success"
COUNT_COLUMN = "episode/count"
GATE_FILE = "speed_gate.json"  # the gate of an SB3 checkpoint, beside its model


class GateState(NamedTuple):
    """The gate of one run: its stage, the highest stage it may still reach, and the updates at
    the current stage (a ring of the last `window` updates' finished episodes)."""

    stage: Any  # () int
    top_stage: Any  # () int, lowered by a fallback, never raised again
    successes: Any  # (window,) successful episodes per update at the current stage
    episodes: Any  # (window,) finished episodes per update at the current stage
    recorded: Any  # () int, updates recorded at the current stage (the window is full at `window`)


def initial_gate(num_stages: int, window: int, xp=np) -> GateState:
    """The gate at the first stage, with an empty window of `window` updates."""
    return GateState(xp.asarray(0, xp.int32), xp.asarray(num_stages - 1, xp.int32),
                     xp.zeros(window), xp.zeros(window), xp.asarray(0, xp.int32))


def window_full(gate: GateState):
    """Whether the window holds `window` updates of the current stage."""
    return gate.recorded >= gate.successes.shape[0]


def window_success(gate: GateState, xp=np):
    """Success rate over the window (0 where no episode finished); meaningful once window_full."""
    episodes = gate.episodes.sum()
    return xp.where(episodes > 0, gate.successes.sum() / xp.maximum(episodes, 1.0), 0.0)


def gate_update(gate: GateState, schedule, step_progress, successes, episodes, min_success: float,
                fallback_success: float, xp=np) -> GateState:
    """Record one update's finished episodes (`successes` of `episodes`) and move the stage: one
    stage down, for good, where a full window succeeded less than `fallback_success`; else one
    stage up where the steps (`step_progress`) are past the current stage, the top stage allows it
    and a full window succeeded at least `min_success`. A stage change empties the window."""
    window = gate.successes.shape[0]
    slot = xp.arange(window) == gate.recorded % window
    gate = gate._replace(successes=xp.where(slot, successes, gate.successes),
                         episodes=xp.where(slot, episodes, gate.episodes), recorded=gate.recorded + 1)
    full, success = window_full(gate), window_success(gate, xp)
    wanted = xp.minimum(stage_index(schedule, step_progress, xp), gate.top_stage)
    fall = full & (gate.stage > 0) & (success < fallback_success)  # this limit loses what the one below earned
    rise = ~fall & full & (wanted > gate.stage) & (success >= min_success)  # each stage earned at its own limit
    changed = fall | rise
    return GateState(
        stage=xp.where(fall, gate.stage - 1, xp.where(rise, gate.stage + 1, gate.stage)).astype(xp.int32),
        top_stage=xp.where(fall, gate.stage - 1, gate.top_stage).astype(xp.int32),
        successes=xp.where(changed, 0.0, gate.successes),
        episodes=xp.where(changed, 0.0, gate.episodes),
        recorded=xp.where(changed, 0, gate.recorded).astype(xp.int32),
    )


def gated_progress(gate: GateState, schedule, step_progress, xp=np):
    """The progress the environments get at `step_progress`: the steps' own while they are within
    the gate's stage, else the stage's start (so v_max stays the stage's)."""
    starts = xp.asarray([start for start, _ in schedule])
    within = stage_index(schedule, step_progress, xp) == gate.stage
    return xp.where(within, step_progress, starts[gate.stage])


class SuccessGatedCurriculum:
    """The training progress the environments get, held at the current stage's start until the
    stage's recent training success reaches `min_success`, and stepped back a stage (for good)
    where it falls below `fallback_success` (the SB3 trainer's gate; NumPy)."""

    def __init__(self, schedule, min_success: float, window_updates: int,
                 fallback_success: float = 0.0):
        # SB3Config checks the settings (speed_gate_success, speed_gate_window, speed_gate_fallback).
        self.schedule = tuple(tuple(entry) for entry in schedule)
        self.min_success = float(min_success)
        self.fallback_success = float(fallback_success)
        self.state = initial_gate(len(self.schedule), int(window_updates))

    @property
    def stage(self) -> int:
        return int(self.state.stage)

    @property
    def top_stage(self) -> int:
        return int(self.state.top_stage)

    @property
    def speed_limit_mps(self) -> float:
        return float(self.schedule[self.stage][1])

    def window_success(self) -> float | None:
        """Success rate over the full window of updates at the current stage (None until full)."""
        return float(window_success(self.state)) if window_full(self.state) else None

    def update(self, step_progress: float, successes: float, episodes: float) -> float:
        """Record one update's finished episodes (`successes` of `episodes`); return the progress
        for the next rollout (`gated_progress`)."""
        self.state = gate_update(self.state, self.schedule, float(step_progress), float(successes),
                                 float(episodes), self.min_success, self.fallback_success)
        return self.progress(step_progress)

    def progress(self, step_progress: float) -> float:
        """The progress the environments get at `step_progress` in the current stage: the steps'
        own within it, else the stage's start (so v_max stays the stage's)."""
        return float(gated_progress(self.state, self.schedule, float(step_progress)))

    def update_from_scalars(self, env_steps: int, total_steps: int, scalars: dict) -> float:
        """update() from one row of the trainer's scalars (episode/success is the mean over
        episode/count finished episodes; no episode finished: neither is there)."""
        episodes = float(scalars.get(COUNT_COLUMN) or 0.0)
        success = scalars.get(SUCCESS_COLUMN)
        successes = float(success) * episodes if episodes and success is not None and np.isfinite(success) else 0.0
        return self.update(float(training_progress(env_steps, total_steps)), successes, episodes)

    def save(self, path) -> None:
        """Write the gate (stage, top stage, window) as JSON to `path`, atomically."""
        state = {"stage": self.stage, "top_stage": self.top_stage, "recorded": int(self.state.recorded),
                 "successes": [float(x) for x in self.state.successes],
                 "episodes": [float(x) for x in self.state.episodes]}
        atomic_write_text(path, json.dumps(state, indent=1) + "\n")

    def restore(self, path, step_progress: float) -> float:
        """The gate `save` wrote to `path`; returns the progress for the next rollout at
        `step_progress`. Raises ValueError naming the file and the field that does not fit."""
        try:
            state = json.loads(Path(path).read_text())
            fields = {name: state[name] for name in GateState._fields}
        except (OSError, ValueError, TypeError, KeyError) as error:
            raise ValueError(f"{path}: not a speed gate file ({type(error).__name__}: {error})") from None
        window = self.state.successes.shape[0]
        for name in ("successes", "episodes"):
            if not isinstance(fields[name], list) or len(fields[name]) != window:
                raise ValueError(f"{path}: field '{name}' = {fields[name]!r} is not a list of "
                                 f"speed_gate_window = {window} numbers")
        stages = len(self.schedule)
        for name in ("stage", "top_stage"):
            if not isinstance(fields[name], int) or not 0 <= fields[name] < stages:
                raise ValueError(f"{path}: field '{name}' = {fields[name]!r} is not a stage of the "
                                 f"{stages}-stage speed schedule")
        self.state = GateState(np.asarray(fields["stage"], np.int32), np.asarray(fields["top_stage"], np.int32),
                               np.asarray(fields["successes"], float), np.asarray(fields["episodes"], float),
                               np.asarray(int(fields["recorded"]), np.int32))
        return self.progress(step_progress)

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
