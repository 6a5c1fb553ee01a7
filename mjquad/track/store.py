"""Writing a guiding path into a track file while keeping the rest of the file as written.

The file is edited as text, not re-dumped from YAML, so comments, key order and formatting of
everything but the `guiding_path:` block survive. The block is replaced in place when present,
else appended at the end.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

# A top-level key line: starts at column 0 with a name followed by a colon.
_TOP_LEVEL_KEY = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\s*:")
_DECIMALS = 3  # mm precision is far below the planning resolution


def guiding_path_block(points, header: str | None = None) -> str:
    """YAML text of a `guiding_path:` block for points (P, 3) m, one flow list per line."""
    lines = [f"# {line}" for line in (header.splitlines() if header else [])]
    lines.append("guiding_path:")
    for point in np.asarray(points, dtype=np.float64).reshape(-1, 3):
        coords = ", ".join(f"{round(float(c), _DECIMALS) + 0.0:g}" for c in point)
        lines.append(f"  - [{coords}]")
    return "\n".join(lines) + "\n"


def replace_guiding_path(text: str, points, header: str | None = None) -> str:
    """Track file text with its guiding_path block (and the comment lines right above it)
    replaced by the given points (P, 3)."""
    lines = text.splitlines(keepends=True)
    start = next((i for i, line in enumerate(lines) if line.startswith("guiding_path:")), None)
    block = guiding_path_block(points, header)
    if start is None:
        body = text if text.endswith("\n") or not text else text + "\n"
        return body + block
    end = start + 1
    while end < len(lines) and not _TOP_LEVEL_KEY.match(lines[end]):
        end += 1
    # Trailing comment or blank lines belong to whatever follows, not to the old block.
    while end > start + 1 and not lines[end - 1].strip().startswith("-"):
        end -= 1
    while start > 0 and lines[start - 1].startswith("#"):
        start -= 1
    return "".join(lines[:start]) + block + "".join(lines[end:])


def write_guiding_path(path, points, header: str | None = None) -> None:
    """Store the guiding path (P, 3) in the track file at `path`."""
    path = Path(path)
    path.write_text(replace_guiding_path(path.read_text(), points, header))
