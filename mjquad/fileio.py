"""Atomic file writes: a file the package writes is either the old one or the complete new one.

A process killed mid-write (kill -9, power loss) must never leave a half file behind that a later
load trips over. Every writer goes through `atomic_write`: the data goes to a temporary file in the
same folder, is flushed and fsynced, and is renamed over the target (a rename within one file
system is atomic on POSIX). The file gets mode 0644 (mkstemp's 0600 would hide a user's policy
from other accounts).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

FILE_MODE = 0o644


@contextlib.contextmanager
def atomic_write(path, mode: str = "wb", encoding: str | None = None):
    """Open a temporary file beside `path` for writing; on a clean exit it replaces `path`.

    mode: "wb" or "w" (text, `encoding` defaults to UTF-8). On an exception the temporary file
    is removed and `path` is left as it was.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_write: mode must be 'wb' or 'w', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, temp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        if mode == "w":
            stream = os.fdopen(handle, "w", encoding=encoding or "utf-8", newline="")
        else:
            stream = os.fdopen(handle, "wb")
        with stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temp_name, FILE_MODE)
        os.replace(temp_name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.remove(temp_name)
        raise


def atomic_write_bytes(path, data: bytes) -> None:
    """Write `data` to `path` atomically."""
    with atomic_write(path, "wb") as stream:
        stream.write(data)


def atomic_write_text(path, text: str) -> None:
    """Write `text` (UTF-8) to `path` atomically."""
    with atomic_write(path, "w") as stream:
        stream.write(text)


class UnreadableFileError(ValueError):
    """A stored file cannot be read back: truncated, bit-flipped, empty, or not of its format."""


def read_npz(path, what: str = ".npz file") -> dict:
    """Every array of the .npz at `path`, read in full (so a bad CRC shows up here).

    Raises FileNotFoundError when the file is missing and UnreadableFileError, one line naming
    the file, for anything else that stops it from being read: numpy's own message for a file that
    is not a zip archive ("pickled data, load it unsafely") would point a user the wrong way.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    if not zipfile.is_zipfile(path):
        size = path.stat().st_size
        reason = "the file is empty" if size == 0 else f"not a zip archive ({size} bytes)"
        raise UnreadableFileError(f"{path}: not a readable {what}: {reason}")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except Exception as error:  # BadZipFile, EOFError, zlib.error, CRC, header or pickle errors
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise UnreadableFileError(f"{path}: not a readable {what}: {reason}") from None


class UnreadableCacheWarning(UserWarning):
    """A cache file could not be read and is being rebuilt (the message names the file)."""
