"""Bookkeeping of one run folder: its lock, its stored settings, its progress log on resume, and
the signals that end a training with a checkpoint.

A run folder is used by one training at a time: `RunLock` holds <run>/train.lock (the trainer's
process id) for as long as the training runs; a second trainer is refused, and the lock of a
process that no longer exists (killed with -9) is taken over. config.yaml keeps the settings that
shape the run (checkpoint, evaluation and export cadence) and the original command line, so that
`--resume` continues the same run; every resume appends its own command under "resumed".
"""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import sys
from pathlib import Path

import yaml

from mjquad.fileio import atomic_write, atomic_write_text

LOCK_FILE = "train.lock"
CONFIG_FILE = "config.yaml"
PROGRESS_FILE = "progress.csv"
# Options of `mjquad train` that are part of a run: stored in config.yaml, restored by --resume.
RUN_SETTINGS = ("checkpoint_every", "eval_every", "eval_runs", "export_every")


class RunFolderError(ValueError):
    """A run folder cannot be used: locked by another training, or its config.yaml is unreadable."""


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # a process of another user holds that id
        return True
    return True


class RunLock:
    """<run>/train.lock for the lifetime of a training (a context manager)."""

    def __init__(self, run_dir):
        self.path = Path(run_dir) / LOCK_FILE
        self.took_over_from: int | None = None

    def __enter__(self) -> "RunLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            handle = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = self._holder()
            if holder is not None and holder != os.getpid() and _process_exists(holder):
                raise RunFolderError(f"{self.path}: the run folder is in use by another training "
                                     f"(process {holder}); wait for it to end or stop it") from None
            # The holder died without releasing it (kill -9, power loss): take the lock over.
            self.took_over_from = holder
            atomic_write_text(self.path, f"{os.getpid()}\n")
            return self
        with os.fdopen(handle, "w") as stream:
            stream.write(f"{os.getpid()}\n")
        return self

    def _holder(self) -> int | None:
        try:
            return int(self.path.read_text().strip())
        except (OSError, ValueError):
            return None

    def __exit__(self, *exc) -> None:
        if self._holder() == os.getpid():
            with contextlib.suppress(FileNotFoundError):
                self.path.unlink()


class StopSignals:
    """SIGINT and SIGTERM set `received` instead of killing the process, while active (a context
    manager), so the trainer can write a checkpoint and end. A second signal ends it at once."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received: int | None = None
        self._previous = {}

    def __call__(self) -> bool:
        return self.received is not None

    def _handle(self, signum, frame) -> None:
        if self.received is not None:
            raise KeyboardInterrupt
        self.received = signum
        print(f"mjquad train: {signal.Signals(signum).name} received: writing a checkpoint, then "
              "stopping (send it again to stop at once)", file=sys.stderr)

    def __enter__(self) -> "StopSignals":
        for signum in self.SIGNALS:
            self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    @property
    def exit_status(self) -> int:
        """The shell's status of a process ended by the signal: 128 + its number."""
        return 128 + int(self.received)


def read_run_config(run_dir) -> dict:
    """The stored config.yaml of a run folder; RunFolderError naming the file and field."""
    path = Path(run_dir) / CONFIG_FILE
    if not Path(run_dir).is_dir():
        raise RunFolderError(f"{run_dir}: no such run folder")
    try:
        saved = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise RunFolderError(f"{path}: no config.yaml in the run folder (not a run folder?)") from None
    except (OSError, UnicodeDecodeError) as error:
        raise RunFolderError(f"{path}: cannot read the run's config ({error})") from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        line = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(error, "problem", None) or type(error).__name__
        raise RunFolderError(f"{path}: malformed YAML{line}: {problem}") from None
    if not isinstance(saved, dict):
        raise RunFolderError(f"{path}: expected a mapping of trainer, env, config, got {type(saved).__name__}")
    for field, kind in (("trainer", str), ("env", str), ("config", dict)):
        if not isinstance(saved.get(field), kind):
            raise RunFolderError(f"{path}: field '{field}' = {saved.get(field)!r}: must be a {kind.__name__}")
    if not isinstance(saved.get("env_kwargs") or {}, dict):
        raise RunFolderError(f"{path}: field 'env_kwargs' = {saved['env_kwargs']!r}: must be a mapping")
    if not isinstance(saved.get("run") or {}, dict):
        raise RunFolderError(f"{path}: field 'run' = {saved['run']!r}: must be a mapping")
    return saved


def write_run_config(run_dir, document: dict) -> None:
    atomic_write_text(Path(run_dir) / CONFIG_FILE, yaml.safe_dump(document, sort_keys=False))


def truncate_progress(run_dir, env_steps: int) -> int:
    """Drop the rows of <run>/progress.csv logged after `env_steps` (the checkpoint a resume
    starts from), so that after the resume every step appears once, in order. Returns the number
    of rows dropped."""
    path = Path(run_dir) / PROGRESS_FILE
    if not path.is_file():
        return 0
    with open(path, newline="", encoding="utf-8") as existing:
        reader = csv.reader(existing)
        header = next(reader, None)
        rows = list(reader)
    if header is None or "env_steps" not in header:
        return 0
    column = header.index("env_steps")
    kept, last_steps = [], -1
    for row in rows:
        try:
            steps = int(row[column])
        except (IndexError, ValueError):  # a row cut short by a kill: drop it
            continue
        if len(row) == len(header) and last_steps < steps <= env_steps:
            kept.append(row)
            last_steps = steps
    if len(kept) == len(rows):
        return 0
    with atomic_write(path, "w") as out:
        writer = csv.writer(out)
        writer.writerow(header)
        writer.writerows(kept)
    return len(rows) - len(kept)
