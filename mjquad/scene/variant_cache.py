"""What the procedural generators share (mjquad.scene.random_forest, random_mixed): redrawing a
seed until its track can be planned, a per-machine cache of drawn variants, one atomic file
per seed, filled by spawned worker processes where many seeds are missing, and the
`waypoint_margin_m` world keyword of the procedural env IDs (with_waypoint_margin).

Each generator keeps its own variant type, file fields and CACHE_VERSION; this module only
knows paths and callables.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import numbers
import os
import warnings
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

from mjquad.fileio import UnreadableCacheWarning, UnreadableFileError
from mjquad.track.planner import PlannerError

# Draws of one seed before it counts as unplannable (each draw is a new world from a derived seed).
MAX_REDRAWS = 20
# Fewer missing seeds than this are drawn in the calling process: spawning workers costs seconds.
POOL_MIN_SEEDS = 32


def first_plannable(scene_name: str, seed: int, attempt):
    """attempt(0), attempt(1), ... until one returns instead of raising PlannerError; a
    PlannerError naming the scene and the seed if MAX_REDRAWS draws all fail."""
    error = None
    for index in range(MAX_REDRAWS):
        try:
            return attempt(index)
        except PlannerError as failure:
            error = failure
    raise PlannerError(f"{scene_name} seed {seed}: no track could be planned in {MAX_REDRAWS} "
                       f"draws (last: {error})")


def cache_folder(scene_name: str, cache_version: int, collision_radius_m: float,
                 distribution) -> Path:
    """$MJQUAD_CACHE (default ~/.cache/mjquad)/<scene_name>/<hash of the generator's cache
    version, the collision radius and the distribution's repr>/."""
    root = Path(os.environ.get("MJQUAD_CACHE", Path.home() / ".cache" / "mjquad"))
    text = f"{cache_version} {float(collision_radius_m)!r} {distribution!r}"
    return root / scene_name / hashlib.sha256(text.encode()).hexdigest()[:16]


def with_waypoint_margin(distribution, waypoint_margin_m: float | None):
    """`distribution` with its waypoint_margin_m replaced (None: as it is). The margin is stored
    as a float: it is part of the cache key (the distribution's repr), where 1 and 1.0 would name
    two folders for one bank. ValueError unless it is a finite number >= 0 (m)."""
    if waypoint_margin_m is None:
        return distribution
    is_number = isinstance(waypoint_margin_m, numbers.Real) and not isinstance(waypoint_margin_m,
                                                                                bool)
    if not (is_number and math.isfinite(waypoint_margin_m) and waypoint_margin_m >= 0):
        raise ValueError(f"waypoint_margin_m must be a finite number >= 0 (m), got "
                         f"{waypoint_margin_m!r}")
    return dataclasses.replace(distribution, waypoint_margin_m=float(waypoint_margin_m))


def through_cache(path: Path, load, draw, save):
    """load(path) where that file reads back, else draw() and save(path, variant). A file that
    does not read back (load raises OSError or UnreadableFileError, whose message names it) is
    drawn again with a one-line UnreadableCacheWarning; an unwritable cache only costs the
    caching."""
    if path.is_file():
        try:
            return load(path)
        except (OSError, UnreadableFileError) as error:
            warnings.warn(f"{error}; drawing the variant again", UnreadableCacheWarning,
                          stacklevel=3)
    variant = draw()
    try:
        save(path, variant)
    except OSError:
        pass
    return variant


def fill_cache(folder: Path, seeds, cached_variant, distribution, collision_radius_m: float,
               processes: int | None) -> None:
    """Draw the seeds that have no file in `folder` yet with cached_variant(seed, distribution,
    collision_radius_m) in `processes` spawned workers (None or 1, or few missing seeds: none;
    the caller then draws them itself). Spawned, not forked: the caller may already run JAX's
    threads, which fork breaks, so a script that asks for workers must guard its top level with
    `if __name__ == "__main__":`, as the `mjquad` command does."""
    missing = [seed for seed in seeds if not (folder / f"{seed}.npz").is_file()]
    workers = 1 if processes is None else int(processes)
    if workers <= 1 or len(missing) < POOL_MIN_SEEDS:
        return
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        list(pool.map(cached_variant, missing, [distribution] * len(missing),
                      [collision_radius_m] * len(missing),
                      chunksize=max(1, len(missing) // (4 * workers))))
