"""Training scalars to TensorBoard and to a CSV file with the same columns.

Scalars: episode return, length and success, every reward term, speed, waypoints passed (whatever
metrics the environment reports, as "episode/<name>"), the loss diagnostics and steps/s.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from mjquad.fileio import atomic_write


def chunk_scalars(log: dict) -> dict:
    """Reduce a JAX PPO chunk log ({name: (K,)}) to scalars.

    Episode sums are divided by the number of episodes that ended in the chunk (NaN when none
    ended, so the CSV keeps its columns), and "track_start/" sums by the number of those that
    started at the track's start ("track_start/count"); loss diagnostics are averaged; the
    learning rate and the speed gate's curriculum/* are the chunk's last (with R runs, the mean
    of the runs' last).
    """
    scalars = {}
    counts = {prefix: float(np.sum(log.get(f"{prefix}/count", 0.0))) for prefix in ("episode", "track_start")}
    for name, values in log.items():
        prefix = name.split("/", 1)[0]
        if prefix in counts and name == f"{prefix}/count":
            scalars[name] = counts[prefix]
        elif prefix in counts:
            scalars[name] = float(np.sum(values)) / counts[prefix] if counts[prefix] > 0 else float("nan")
        elif name == "learning_rate" or name.startswith("curriculum/"):
            scalars[name] = float(np.mean(np.asarray(values)[..., -1]))  # (K,), or (R, K) with R runs
        else:
            scalars[name] = float(np.mean(values))
    return scalars


class RunLogger:
    """Writes scalars against the env-step count to <run_dir>/tb (TensorBoard) and <run_dir>/progress.csv.

    A resumed run appends to the existing CSV; a scalar that first appears later widens the header.
    """

    def __init__(self, run_dir, tensorboard: bool = True):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.run_dir / "progress.csv"
        self._columns = None
        if self.csv_path.exists() and self.csv_path.stat().st_size > 0:
            with open(self.csv_path, newline="") as existing:
                self._columns = next(csv.reader(existing), None)
        self._writer = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter  # torch is heavy: import only when used

            self._writer = SummaryWriter(log_dir=str(self.run_dir / "tb"))

    def write(self, env_steps: int, scalars: dict) -> None:
        for name, value in scalars.items():
            if self._writer is not None and np.isfinite(value):
                self._writer.add_scalar(name, value, env_steps)
        row = {"env_steps": env_steps, **scalars}
        if self._columns is None or not set(row) <= set(self._columns):
            self._extend_columns(list(row))
        with open(self.csv_path, "a", newline="") as out:
            csv.DictWriter(out, fieldnames=self._columns, restval="").writerow(row)

    def _extend_columns(self, names: list) -> None:
        """Rewrite the CSV with a header that also holds `names` (a metric appeared late)."""
        rows = []
        if self.csv_path.exists() and self._columns is not None:
            with open(self.csv_path, newline="") as existing:
                rows = list(csv.DictReader(existing))
        self._columns = (self._columns or []) + [name for name in names if name not in (self._columns or [])]
        with atomic_write(self.csv_path, "w") as out:  # a kill mid-rewrite keeps the old log
            writer = csv.DictWriter(out, fieldnames=self._columns, restval="")
            writer.writeheader()
            writer.writerows(rows)

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
