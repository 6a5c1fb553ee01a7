"""The speed curriculum (thesis §4.3): the upper speed limit v_max by training progress, and
what training progress is (`training_progress`).

One array function for both backends and the config: NumPy for the CPU backend and
TaskConfig.speed_limit_mps, jax.numpy with a traced progress for MJX.
"""

from __future__ import annotations

import numpy as np


def stage_index(schedule, training_progress, xp=np):
    """Index of the entry of `schedule` ((start progress, v_max), ... by ascending start) in
    effect at `training_progress`: the last whose start <= progress, the first below the first
    start."""
    starts = xp.asarray([start for start, _ in schedule])
    return xp.clip(xp.sum(training_progress >= starts) - 1, 0, len(schedule) - 1)


def speed_limit_mps(schedule, training_progress, xp=np):
    """v_max (m/s) of `schedule` at `training_progress` (the entry of stage_index)."""
    values = xp.asarray([value for _, value in schedule])
    return values[stage_index(schedule, training_progress, xp)]


def training_progress(done, total: int, xp=np):
    """The training progress of a run, the one definition the speed curriculum reads (the
    environments' set_training_progress and info["train_progress"]) and policy files store
    (TaskConfig.training_progress): the fraction done / total of the run's environment steps,
    in [0, 1]. Counting updates instead gives the same fraction, each update being the same
    number of steps. `done` may be traced (xp=jax.numpy); `total` is a count of the run."""
    return xp.clip(xp.asarray(done) / max(total, 1), 0.0, 1.0)
