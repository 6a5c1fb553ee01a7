"""Procedural forests with a track each: the training distribution of MjQuad-ForestRandom-v0.

A variant is drawn from one integer seed: first the forest's own parameters (trunk density, trunk
radii, minimum gap between trunks, all uniform in the ranges of `ForestDistribution`), then its
trunks by dart throwing (mjquad.scene.forest.place_trunks), then a track: a start near the patch's
-x end and 2-6 waypoints towards its +x end at random lateral offsets and heights, each passed
along the direction from the previous point. Trunks closer than the drone's collision radius plus
`waypoint_margin_m` (surface to point) to the start or a waypoint are removed, the way a gate
sits in a clearing. Last, the guiding path is planned automatically (mjquad.track.planner on the
variant's SDF) with clearances of the collision radius plus `planner_margin_m` (the search) and
`planner_min_margin_m` (every segment); a seed whose track cannot be planned draws again from a
derived seed, so every seed yields a variant. The margins are mjquad.track.clearances'; a
variant is drawn for one collision radius (default: the shipped platform's).

All variants share one patch, so they share the flight volume, and every trunk is a vertical
capsule from the ground to above the flight ceiling: the obstacles of a variant are fully given
by trunk centres (x, y) and radii, which the task uses for an exact, analytic SDF and for the
depth rays on both backends (mjquad.task.obstacles, mjquad.backends.trunk_rays).

Drawing a variant takes about 0.13 s on one core (mostly the planner), so drawn variants are kept
in a per-machine cache (`cache_dir`, per distribution and collision radius), one atomic file
per seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjquad.fileio import UnreadableFileError, atomic_write, read_npz
from mjquad.scene.forest import ForestParams, place_trunks
from mjquad.scene.mjcf import SceneDescription, ground_plane, vertical_capsule
from mjquad.scene.variant_cache import cache_folder, fill_cache, first_plannable, through_cache
from mjquad.sdf.analytic import Primitives
from mjquad.sdf.bake import BakeParams, grid_layout
from mjquad.sdf.grid import SDFGrid
from mjquad.track import clearances
from mjquad.track.planner import PlannerSettings, plan_guiding_path
from mjquad.track.schema import Track

SCENE_NAME = "forest_random"
# Part of the cache key: raise it whenever the drawing of a variant changes.
CACHE_VERSION = 1


@dataclass(frozen=True)
class ForestDistribution:
    """Ranges the forest and track parameters of a variant are drawn from (metres)."""

    length_m: float = 40.0  # patch extent along x (the direction of flight), centred on 0
    width_m: float = 16.0  # patch extent along y
    density_range_per_m2: tuple = (0.02, 0.08)
    radius_low_range_m: tuple = (0.1, 0.2)  # each forest's smallest trunk radius
    radius_high_range_m: tuple = (0.25, 0.45)  # and its largest
    min_gap_range_m: tuple = (1.2, 2.5)  # free distance between trunk surfaces
    trunk_height_m: float = 8.0  # above the flight ceiling: trunks are walls in z
    flight_ceiling_m: float = 6.0
    waypoint_count_range: tuple = (2, 6)  # inclusive
    altitude_range_m: tuple = (1.5, 4.0)  # of the start and the waypoints
    lateral_margin_m: float = 2.5  # waypoints keep this from the patch's long sides
    end_margin_m: float = 3.0  # start and last waypoint keep this from the patch's short sides
    waypoint_tolerance_m: float = 1.0
    # Beyond the collision radius (mjquad.track.clearances says why these values): trunk surface
    # to start / waypoint, at least; the guiding path's search; every guiding-path segment.
    waypoint_margin_m: float = clearances.PROCEDURAL_WAYPOINT_MARGIN_M
    planner_margin_m: float = clearances.PROCEDURAL_PLANNING_MARGIN_M
    planner_min_margin_m: float = clearances.PROCEDURAL_PATH_MARGIN_M
    planner_resolution_m: float = 0.2

    @property
    def max_trunks(self) -> int:
        """Upper bound of a variant's trunk count (the padded size of the obstacle arrays)."""
        return int(math.ceil(self.density_range_per_m2[1] * self.length_m * self.width_m))

    @property
    def bounds_lo(self) -> np.ndarray:
        return np.array([-self.length_m / 2, -self.width_m / 2, 0.0])

    @property
    def bounds_hi(self) -> np.ndarray:
        return np.array([self.length_m / 2, self.width_m / 2, self.flight_ceiling_m])


class ForestVariant(NamedTuple):
    """One drawn forest with its track."""

    seed: int
    trunk_xy_m: np.ndarray  # (n, 2) trunk centres
    trunk_radius_m: np.ndarray  # (n,)
    track: Track
    density_per_m2: float  # drawn target density (the placed count may be lower)
    min_gap_m: float


def _uniform(rng, bounds) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def draw_track_points(rng, distribution):
    """Start (3,), waypoints (K, 3): evenly spread along x with jitter, random y and z, on the
    distribution's patch (any distribution with the ForestDistribution's patch and track fields)."""
    d = distribution
    count = int(rng.integers(d.waypoint_count_range[0], d.waypoint_count_range[1] + 1))
    x_start = -d.length_m / 2 + d.end_margin_m
    x_end = d.length_m / 2 - d.end_margin_m
    spacing = (x_end - x_start) / count
    xs = x_start + spacing * (np.arange(1, count + 1) - rng.uniform(0.0, 0.35, count))
    xs[-1] = x_end
    half_y = d.width_m / 2 - d.lateral_margin_m
    ys = rng.uniform(-half_y, half_y, count)
    zs = rng.uniform(d.altitude_range_m[0], d.altitude_range_m[1], count)
    start = np.array([x_start, rng.uniform(-half_y / 2, half_y / 2),
                      rng.uniform(d.altitude_range_m[0], d.altitude_range_m[1])])
    return start, np.stack([xs, ys, zs], axis=-1)


def _clear_points(centres, radii, points, clearance_m):
    """Keep the trunks whose surface is at least clearance_m (horizontally) from every point."""
    if len(radii) == 0:
        return centres, radii
    gaps = np.linalg.norm(centres[:, None, :] - points[None, :, :2], axis=-1) - radii[:, None]
    keep = np.all(gaps >= clearance_m, axis=-1)
    return centres[keep], radii[keep]


def variant_primitives(trunk_xy_m, trunk_radius_m, distribution: ForestDistribution) -> Primitives:
    """The variant's ground plane and trunks as an analytic primitive union."""
    capsules = [((x, y, 0.0), (x, y, distribution.trunk_height_m), r)
                for (x, y), r in zip(trunk_xy_m, trunk_radius_m)]
    return Primitives.build(capsules=capsules, planes=[((0.0, 0.0, 0.0), (0.0, 0.0, 1.0))])


def planning_sdf(trunk_xy_m, trunk_radius_m, distribution: ForestDistribution,
                 source_hash: str = SCENE_NAME) -> SDFGrid:
    """The variant's SDF on a grid at planner_resolution_m over the flight volume (for the
    guiding-path planner). The trunks reach above the grid, so their distance is horizontal and
    the grid is a 2-D field extruded along z, min-ed with the ground's height: exact at the
    voxel centres at and above the ground, and far cheaper than sampling capsules in 3-D."""
    d = distribution
    origin, shape = grid_layout(d.bounds_lo, d.bounds_hi,
                                BakeParams(resolution_m=d.planner_resolution_m, padding_m=0.4))
    axes = [origin[i] + d.planner_resolution_m * np.arange(shape[i]) for i in range(3)]
    values = np.broadcast_to(axes[2][None, None, :], shape).copy()  # the ground: height
    if len(trunk_radius_m):
        x, y = np.meshgrid(axes[0], axes[1], indexing="ij")
        horizontal = (np.hypot(x[..., None] - trunk_xy_m[:, 0], y[..., None] - trunk_xy_m[:, 1])
                      - trunk_radius_m).min(axis=-1)  # (nx, ny)
        values = np.minimum(values, horizontal[:, :, None])
    return SDFGrid(values=values, origin=origin, spacing_m=d.planner_resolution_m,
                   source_hash=source_hash)


def collision_radius_or_shipped(collision_radius_m: float | None) -> float:
    """collision_radius_m (m), or the shipped platform's (models/platform.yaml) for None: the
    default of the generators' functions for a caller without a platform of its own."""
    if collision_radius_m is not None:
        return float(collision_radius_m)
    from mjquad.quad.params import load_platform

    return float(load_platform().collision_radius_m)


def _attempt(seed: int, attempt: int, distribution: ForestDistribution,
             collision_radius_m: float) -> ForestVariant:
    d = distribution
    rng = np.random.default_rng([seed, attempt])
    density = _uniform(rng, d.density_range_per_m2)
    radius_range = (_uniform(rng, d.radius_low_range_m), _uniform(rng, d.radius_high_range_m))
    min_gap = _uniform(rng, d.min_gap_range_m)
    params = ForestParams(size_x_m=d.length_m, size_y_m=d.width_m, density_per_m2=density,
                          trunk_radius_range_m=radius_range, min_gap_m=min_gap,
                          trunk_height_m=d.trunk_height_m, flight_ceiling_m=d.flight_ceiling_m,
                          seed=int(rng.integers(2**31)))
    centres, radii = place_trunks(params)
    start, waypoints = draw_track_points(rng, d)
    centres, radii = _clear_points(centres, radii, np.vstack([start, waypoints]),
                                   collision_radius_m + d.waypoint_margin_m)
    previous = np.vstack([start, waypoints[:-1]])
    directions = waypoints - previous
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    sdf = planning_sdf(centres, radii, d, source_hash=f"{SCENE_NAME}-{seed}-{attempt}")
    path = plan_guiding_path(
        sdf, start, waypoints, collision_radius_m + d.planner_margin_m, directions=directions,
        min_clearance_m=collision_radius_m + d.planner_min_margin_m,
        bounds_lo=d.bounds_lo + [0, 0, 0.5],
        bounds_hi=d.bounds_hi - [0, 0, 0.5],
        settings=PlannerSettings(resolution_m=d.planner_resolution_m))
    yaw = float(np.arctan2(directions[0, 1], directions[0, 0]))
    track = Track(
        name=f"{SCENE_NAME}_{seed}", file=Path(f"<{SCENE_NAME} seed {seed}>"), scene=SCENE_NAME,
        start_position=start, start_yaw_rad=yaw, start_velocity=np.zeros(3),
        waypoint_positions=waypoints, waypoint_directions=directions,
        waypoint_tolerances_m=np.full(len(waypoints), d.waypoint_tolerance_m),
        guiding_path=path, train=True, eval=True,
        description=(f"procedural forest, seed {seed}: {len(radii)} trunks, density "
                     f"{density:.3f}/m2, radii {radius_range[0]:.2f}-{radius_range[1]:.2f} m, "
                     f"gap {min_gap:.2f} m"))
    return ForestVariant(seed, centres, radii, track, density, min_gap)


def sample_forest_variant(seed: int, distribution: ForestDistribution = ForestDistribution(),
                          collision_radius_m: float | None = None) -> ForestVariant:
    """The variant of `seed` (deterministic) for a drone of collision_radius_m (default: the
    shipped platform's), which the track's clearances build on. Raises PlannerError only if
    every redraw fails."""
    radius = collision_radius_or_shipped(collision_radius_m)
    return first_plannable(SCENE_NAME, seed,
                           lambda attempt: _attempt(int(seed), attempt, distribution, radius))


def cache_dir(distribution: ForestDistribution = ForestDistribution(),
              collision_radius_m: float | None = None) -> Path:
    """Where drawn variants are kept: $MJQUAD_CACHE (default ~/.cache/mjquad)/forest_random/<hash
    of the distribution, the collision radius and this module's version of the drawing>/."""
    return cache_folder(SCENE_NAME, CACHE_VERSION, collision_radius_or_shipped(collision_radius_m),
                        distribution)


def _save_variant(path: Path, variant: ForestVariant) -> None:
    """Write atomically (mjquad.fileio), so a killed writer leaves no half file."""
    track = variant.track
    with atomic_write(path, "wb") as stream:
        np.savez(stream, trunk_xy_m=variant.trunk_xy_m, trunk_radius_m=variant.trunk_radius_m,
                 density_per_m2=variant.density_per_m2, min_gap_m=variant.min_gap_m,
                 start=track.start_position, yaw=track.start_yaw_rad,
                 waypoints=track.waypoint_positions, directions=track.waypoint_directions,
                 tolerances=track.waypoint_tolerances_m, path=track.guiding_path,
                 description=track.description)


# The shape of every numeric field of a cache file; "n" trunks, "k" waypoints, "p" path points.
_CACHE_SHAPES = {"trunk_xy_m": ("n", 2), "trunk_radius_m": ("n",), "density_per_m2": (),
                 "min_gap_m": (), "start": (3,), "yaw": (), "waypoints": ("k", 3),
                 "directions": ("k", 3), "tolerances": ("k",), "path": ("p", 3)}


def _check_cache_fields(path: Path, stored: dict) -> None:
    """UnreadableFileError naming the field unless every field has its shape and finite values."""
    sizes = {}
    for name, shape in _CACHE_SHAPES.items():
        if name not in stored:
            raise UnreadableFileError(f"{path}: field '{name}' is missing")
        value = stored[name]
        ok = value.ndim == len(shape) and np.issubdtype(value.dtype, np.number)
        for axis, size in enumerate(shape if ok else ()):
            if isinstance(size, str):
                ok = ok and sizes.setdefault(size, value.shape[axis]) == value.shape[axis]
            else:
                ok = ok and value.shape[axis] == size
        if not ok:
            raise UnreadableFileError(f"{path}: field '{name}' has shape {value.shape} "
                                      f"(dtype {value.dtype}), expected {shape}")
        if not np.all(np.isfinite(value)):
            raise UnreadableFileError(f"{path}: field '{name}' holds non-finite values")
    if sizes["k"] == 0 or sizes["p"] < 2:
        raise UnreadableFileError(f"{path}: field 'waypoints' or 'path' is empty")
    if "description" not in stored:
        raise UnreadableFileError(f"{path}: field 'description' is missing")


def cached_track(stored: dict, scene_name: str, seed: int) -> Track:
    """The track of a procedural variant from its cache file's arrays (start, yaw, waypoints,
    directions, tolerances, path, description), named <scene_name>_<seed>."""
    return Track(
        name=f"{scene_name}_{seed}", file=Path(f"<{scene_name} seed {seed}>"),
        scene=scene_name, start_position=stored["start"], start_yaw_rad=float(stored["yaw"]),
        start_velocity=np.zeros(3), waypoint_positions=stored["waypoints"],
        waypoint_directions=stored["directions"], waypoint_tolerances_m=stored["tolerances"],
        guiding_path=stored["path"], train=True, eval=True,
        description=str(stored["description"]))


def _load_variant(path: Path, seed: int) -> ForestVariant:
    """The variant stored at `path`; UnreadableFileError (naming the file) for any damage."""
    stored = read_npz(path, "procedural-forest cache file")
    _check_cache_fields(path, stored)
    track = cached_track(stored, SCENE_NAME, seed)
    return ForestVariant(seed, stored["trunk_xy_m"], stored["trunk_radius_m"], track,
                         float(stored["density_per_m2"]), float(stored["min_gap_m"]))


def cached_forest_variant(seed: int, distribution: ForestDistribution = ForestDistribution(),
                          collision_radius_m: float | None = None) -> ForestVariant:
    """sample_forest_variant through the cache (cache_dir): drawn once per seed, radius and
    machine. An unreadable or inconsistent cache file is drawn again (with a one-line warning
    naming it); an unwritable cache folder only costs the caching."""
    radius = collision_radius_or_shipped(collision_radius_m)
    return through_cache(cache_dir(distribution, radius) / f"{int(seed)}.npz",
                         lambda path: _load_variant(path, int(seed)),
                         lambda: sample_forest_variant(seed, distribution, radius), _save_variant)


def sample_forest_variants(seeds, distribution: ForestDistribution = ForestDistribution(),
                           processes: int | None = None,
                           collision_radius_m: float | None = None) -> list[ForestVariant]:
    """The variants of several seeds, in order, through the cache (cached_forest_variant), for
    collision_radius_m (default: the shipped platform's).

    processes: worker processes for the seeds not cached yet (None or 1: this process); see
    mjquad.scene.variant_cache.fill_cache (guard the script's top level with
    `if __name__ == "__main__":`).
    """
    seeds = [int(seed) for seed in seeds]
    radius = collision_radius_or_shipped(collision_radius_m)
    fill_cache(cache_dir(distribution, radius), seeds, cached_forest_variant, distribution, radius,
               processes)
    return [cached_forest_variant(seed, distribution, radius) for seed in seeds]


def variant_scene(variant: ForestVariant,
                  distribution: ForestDistribution = ForestDistribution()) -> SceneDescription:
    """An MJCF scene description of one variant, for rendering it (its baked SDF, at 0.2 m,
    serves the plots; the task reads the trunks analytically)."""
    d = distribution
    geoms = [ground_plane(d.length_m / 2 + 5, d.width_m / 2 + 5)]
    for index, ((x, y), radius) in enumerate(zip(variant.trunk_xy_m, variant.trunk_radius_m)):
        geoms.append(vertical_capsule(f"trunk_{index:03d}", x, y, 0.0, d.trunk_height_m, radius,
                                      "trunk"))
    return SceneDescription(
        name=f"{SCENE_NAME}_{variant.seed}", geoms=tuple(geoms),
        flight_bounds_lo=tuple(d.bounds_lo), flight_bounds_hi=tuple(d.bounds_hi),
        sdf_resolution_m=0.2, comment=variant.track.description)


def patch_scene(distribution: ForestDistribution = ForestDistribution(),
                name: str = SCENE_NAME) -> SceneDescription:
    """The scene every variant shares: the ground plane and the flight volume, no trunks (the
    trunks are per variant, in the task). models/scenes/forest_random.xml is this scene."""
    d = distribution
    return SceneDescription(
        name=name, geoms=(ground_plane(d.length_m / 2 + 5, d.width_m / 2 + 5),),
        flight_bounds_lo=tuple(d.bounds_lo), flight_bounds_hi=tuple(d.bounds_hi),
        sdf_resolution_m=0.25,
        comment=("the shared ground of mjquad.scene.random_forest variants; their trunks "
                 f"are drawn per variant from {d}"))
