"""The speed curriculum (thesis §4.3): the upper speed limit v_max by training progress.

One array function for both backends and the config: NumPy for the CPU backend and
TaskConfig.speed_limit_mps, jax.numpy with a traced progress for MJX.
"""

from __future__ import annotations

import numpy as np


def speed_limit_mps(schedule, training_progress, xp=np):
    """v_max (m/s) of `schedule` ((start progress, v_max), ... by ascending start) at
    `training_progress`: the value of the last entry whose start <= progress, the first entry's
    below the first start."""
    starts = xp.asarray([start for start, _ in schedule])
    values = xp.asarray([value for _, value in schedule])
    index = xp.clip(xp.sum(training_progress >= starts) - 1, 0, len(schedule) - 1)
    return values[index]
