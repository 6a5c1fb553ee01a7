"""Checks of a track against its scene, and planning of its guiding path.

Collision follows the thesis (§3.5, eq. 3.19): a point collides when SDF(point) < r, with r the
collision radius of the platform flown (passed in by the caller, mjquad.world.tracks). A valid
track has

- its start and every waypoint inside the scene's flight volume and at least r from obstacles;
- a guiding path whose segments stay at least r from obstacles (sampled every
  `PATH_CHECK_STEP_M`), which passes every waypoint in order (the path crosses the waypoint's
  disc in its direction, as the drone must, eq. 3.20) and starts within `MAX_START_OFFSET_M`
  of the start (the task ends episodes that stray far from the path).

A track that gives `clearance_m` (its margin beyond r) must keep r + clearance_m instead of r
everywhere above, and its planned path keeps that too. A track without a guiding path gets one
from the planner, which searches with clearance r + clearance_m, or r + PLANNING_MARGIN_M
(mjquad.track.clearances) for a track without one (then only r is kept where a waypoint sits in a narrower gap); when the planner
finds none, the unreachable waypoint is named.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mjquad.track import geometry
from mjquad.track.clearances import PLANNING_MARGIN_M, clearance_m
from mjquad.track.planner import (PlannerError, PlannerSettings, plan_guiding_path,
                                  segment_distances)
from mjquad.track.schema import Track, TrackError

PATH_CHECK_STEP_M = 0.05  # sample spacing of the guiding-path collision check
MAX_START_OFFSET_M = 1.0  # largest allowed distance from the start to the guiding path


def required_clearance_m(track: Track, radius_m: float) -> float:
    """The distance (m) from obstacles the track's points and path must keep: r + clearance_m."""
    return clearance_m(radius_m, track.clearance_m, 0.0)


def planning_clearance_m(track: Track, radius_m: float) -> float:
    """The clearance (m) the planner's search keeps: r + the track's margin or PLANNING_MARGIN_M
    (mjquad.track.clearances)."""
    return clearance_m(radius_m, track.clearance_m, PLANNING_MARGIN_M)


def _clearance_text(track: Track, radius_m: float) -> str:
    if track.clearance_m is None:
        return f"the collision radius {radius_m} m"
    return (f"the collision radius {radius_m} m + the track's clearance_m {track.clearance_m} m"
            f" = {required_clearance_m(track, radius_m):.3g} m")


def _inside_bounds(points, lo, hi) -> np.ndarray:
    return np.all((points >= lo) & (points <= hi), axis=-1)


def _check_point(track, field, position, distance_m, radius_m, scene):
    required_m = required_clearance_m(track, radius_m)
    if not _inside_bounds(position, scene.flight_bounds_lo, scene.flight_bounds_hi):
        raise TrackError(track.file, field, position,
                         f"outside the flight volume of scene '{scene.name}' "
                         f"{scene.flight_bounds_lo.tolist()} .. {scene.flight_bounds_hi.tolist()}")
    if distance_m < 0.0:
        raise TrackError(track.file, field, position,
                         f"inside an obstacle of scene '{scene.name}' (SDF {distance_m:.3f} m)")
    if distance_m < required_m:
        raise TrackError(track.file, field, position,
                         f"closer to an obstacle ({distance_m:.3f} m) than "
                         f"{_clearance_text(track, radius_m)}")


def _first_passing_segment(path: np.ndarray, position, direction, tolerance_m, first_segment: int):
    """Index of the first path segment at or after first_segment that passes the waypoint, or -1."""
    passed, _ = geometry.waypoint_crossing(path[:-1], path[1:], position, direction, tolerance_m)
    passed[:first_segment] = False
    hits = np.flatnonzero(passed)
    return int(hits[0]) if len(hits) else -1


def check_guiding_path(track: Track, scene, radius_m: float) -> None:
    """Collision, waypoint-order and start-offset checks of track.guiding_path; TrackError."""
    path = track.guiding_path
    outside = np.flatnonzero(~_inside_bounds(path, scene.flight_bounds_lo, scene.flight_bounds_hi))
    if len(outside):
        i = int(outside[0])
        raise TrackError(track.file, f"guiding_path[{i}]", path[i],
                         f"outside the flight volume of scene '{scene.name}'")
    closest = segment_distances(scene.sdf, path[:-1], path[1:], PATH_CHECK_STEP_M).min(axis=-1)
    colliding = np.flatnonzero(closest < required_clearance_m(track, radius_m))
    if len(colliding):
        i = int(colliding[0])
        raise TrackError(track.file, f"guiding_path[{i}]", path[i],
                         f"the segment to guiding_path[{i + 1}] {path[i + 1].tolist()} passes "
                         f"{closest[i]:.3f} m from an obstacle (through an obstacle or closer than "
                         f"{_clearance_text(track, radius_m)})")
    segment = 0
    for k in range(track.num_waypoints):
        segment = _first_passing_segment(path, track.waypoint_positions[k],
                                         track.waypoint_directions[k],
                                         track.waypoint_tolerances_m[k], segment)
        if segment < 0:
            raise TrackError(track.file, "guiding_path", None,
                             f"does not pass waypoint {k} (waypoints[{k}]) within its tolerance "
                             "in its direction after the previous waypoints")
    path_arrays = geometry.path_arrays(path)
    _, _, offset_m = geometry.closest_point_on_path(path_arrays, track.start_position)
    if offset_m > MAX_START_OFFSET_M:
        raise TrackError(track.file, "guiding_path", None,
                         f"passes {float(offset_m):.2f} m from the start position; at most "
                         f"{MAX_START_OFFSET_M} m allowed")


def path_clearance(sdf, guiding_path, clearance_m: float):
    """Where a guiding path comes closest to the scene, and how much of it runs tight.

    Returns (distance m, point (3,), segment index, metres of path closer than clearance_m),
    from the SDF sampled every PATH_CHECK_STEP_M at most along each segment (the validation's
    sampling)."""
    points = np.asarray(guiding_path, dtype=np.float64)
    starts, ends = points[:-1], points[1:]
    distances = segment_distances(sdf, starts, ends, PATH_CHECK_STEP_M)  # (N, M)
    segment, sample = np.unravel_index(int(np.argmin(distances)), distances.shape)
    fraction = sample / (distances.shape[1] - 1)
    closest = starts[segment] + fraction * (ends[segment] - starts[segment])
    # Each sample stands for 1 / (M - 1) of its segment; the two ends for half that each.
    weights = np.full(distances.shape[1], 1.0)
    weights[[0, -1]] = 0.5
    spacing = np.linalg.norm(ends - starts, axis=-1) / (distances.shape[1] - 1)  # (N,)
    tight_m = float(((distances < clearance_m) * weights * spacing[:, None]).sum())
    return float(distances[segment, sample]), closest, int(segment), tight_m


def validate_track(track: Track, scene, radius_m: float) -> None:
    """Check a parsed track against its scene (a mjquad.scene.Scene, module docstring) for a
    collision radius r = radius_m; raises TrackError."""
    check_points(track, scene, radius_m)
    if track.has_guiding_path:
        check_guiding_path(track, scene, radius_m)


def check_points(track: Track, scene, radius_m: float) -> None:
    """Start and waypoints inside the flight volume and clear of obstacles; TrackError."""
    start_distance = float(scene.sdf.query(track.start_position))
    _check_point(track, "start.position", track.start_position, start_distance, radius_m, scene)
    distances = scene.sdf.query(track.waypoint_positions)  # (K,)
    for k in range(track.num_waypoints):
        _check_point(track, f"waypoints[{k}].position", track.waypoint_positions[k],
                     float(distances[k]), radius_m, scene)
    check_waypoint_spacing(track)


def check_waypoint_spacing(track: Track) -> None:
    """Each waypoint lies beyond the tolerance discs of the one before it (TrackError otherwise):
    a waypoint within the previous one's tolerance is passed in the same crossing, or never,
    so such a track validates but cannot be flown."""
    for k in range(1, track.num_waypoints):
        gap_m = float(np.linalg.norm(track.waypoint_positions[k] - track.waypoint_positions[k - 1]))
        reach_m = float(max(track.waypoint_tolerances_m[k], track.waypoint_tolerances_m[k - 1]))
        if gap_m <= reach_m:
            raise TrackError(track.file, f"waypoints[{k}].position", track.waypoint_positions[k],
                             f"{gap_m:.3f} m from waypoints[{k - 1}], within the tolerance {reach_m:g} m: "
                             "the two cannot be passed one after the other")


def plan_track_path(track: Track, scene, radius_m: float,
                    settings: PlannerSettings | None = None) -> np.ndarray:
    """Plan a guiding path (P, 3) m for the track in `scene` for a collision radius `radius_m`;
    TrackError naming an unreachable waypoint."""
    check_points(track, scene, radius_m)  # a point in collision is reported as such
    try:
        return plan_guiding_path(
            scene.sdf, track.start_position, track.waypoint_positions,
            planning_clearance_m(track, radius_m), directions=track.waypoint_directions,
            min_clearance_m=required_clearance_m(track, radius_m), bounds_lo=scene.flight_bounds_lo,
            bounds_hi=scene.flight_bounds_hi, settings=settings)
    except PlannerError as error:
        index = min(error.leg_index or 0, track.num_waypoints - 1)
        raise TrackError(track.file, f"waypoints[{index}]", track.waypoint_positions[index],
                         f"unreachable: {error}") from error


def with_guiding_path(track: Track, points) -> Track:
    """A copy of the track with the given guiding path (P, 3)."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    return dataclasses.replace(track, guiding_path=points)


_PLANNED_PATHS: dict = {}  # (track file text, scene SDF hash, radius) -> (P, 3)


def planned_path_cached(track: Track, scene, radius_m: float) -> np.ndarray:
    """plan_track_path, remembered per track file content, scene SDF and radius (this process)."""
    key = (Path(track.file).read_text(), scene.sdf.source_hash, radius_m)
    if key not in _PLANNED_PATHS:
        _PLANNED_PATHS[key] = plan_track_path(track, scene, radius_m)
    return _PLANNED_PATHS[key]
