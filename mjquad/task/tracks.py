"""Several tracks of one scene stacked into padded arrays, so one environment samples a track id
per reset on either backend (thesis §4.3.1: train-enabled and eval-enabled tracks).

Padding: waypoints beyond a track's count repeat its last waypoint (masked by waypoint_count);
guiding paths repeat their last vertex (zero-length segments, which the path geometry ignores);
checkpoints beyond a track's count sit at its last valid one (masked by checkpoint_count).

Checkpoint c of a track lies at arclength (c + 1) * spacing along its guiding path (§4.3: one per
metre), for every such arclength short of the last waypoint by at least one spacing. Its initial
state is a hover at that path point, facing along the path.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from mjquad.track.geometry import (
    PathArrays,
    closest_point_on_path,
    pad_path,
    path_arrays,
    point_at_arclength,
)

# A waypoint closer than this ahead of a checkpoint counts as passed from it: a hover on the
# waypoint's plane could not cross it again (crossing needs to start strictly behind the plane).
_PASSED_MARGIN_M = 1e-3
# Half-width (m) of the path piece whose direction sets a checkpoint's heading.
_HEADING_HALF_SPAN_M = 0.25


class TrackBankError(ValueError):
    """Tracks cannot be stacked (none given, mixed scenes, or no usable checkpoint)."""


class TrackBank(NamedTuple):
    """T tracks padded to Kmax waypoints, Pmax path vertices and Cmax checkpoints.

    A NamedTuple of arrays, hence a JAX pytree; `bank_as(bank, jax.numpy)` moves it to JAX.
    """

    waypoint_positions_m: object  # (T, Kmax, 3)
    waypoint_directions: object  # (T, Kmax, 3) unit passing directions
    waypoint_tolerances_m: object  # (T, Kmax)
    waypoint_count: object  # (T,) int32
    # (T, Kmax + 1) arclength up to which progress is measured while waypoint k is the next
    # one: waypoint k's own arclength; from k = waypoint count on, the path's end.
    progress_limit_m: object
    path: PathArrays  # guiding paths, (T, Pmax, ...) per field
    path_length_m: object  # (T,)
    checkpoint_spacing_m: object  # () m between checkpoints
    checkpoint_count: object  # (T,) int32, >= 1
    checkpoint_position_m: object  # (T, Cmax, 3) path point of each checkpoint
    checkpoint_yaw_rad: object  # (T, Cmax) heading along the path
    checkpoint_next_waypoint: object  # (T, Cmax) int32, first waypoint ahead of it
    start_position_m: object  # (T, 3)
    start_yaw_rad: object  # (T,)
    start_velocity_mps: object  # (T, 3)
    train: object  # (T,) bool, sampled at training resets
    eval: object  # (T,) bool, sampled at evaluation resets

    @property
    def num_tracks(self) -> int:
        return int(self.waypoint_count.shape[0])

    @property
    def max_checkpoints(self) -> int:
        return int(self.checkpoint_position_m.shape[1])


def bank_as(bank: TrackBank, xp) -> TrackBank:
    """The same bank with every array converted by xp.asarray (e.g. to jax.numpy)."""
    fields = {}
    for name, value in bank._asdict().items():
        if isinstance(value, PathArrays):
            fields[name] = PathArrays(*(xp.asarray(v) for v in value))
        else:
            fields[name] = xp.asarray(value)
    return TrackBank(**fields)


def track_path(bank: TrackBank, track_id) -> PathArrays:
    """Guiding path of each environment's track: fields (N, Pmax, ...) for track_id (N,)."""
    return PathArrays(*(field[track_id] for field in bank.path))


def _waypoint_arclengths(path: PathArrays, waypoints_m):
    """Arclength (K,) of each waypoint (K, 3) on one path: the closest point at or after the
    previous waypoint's, so that a path passing a waypoint twice (racing_0's second leg runs
    0.8 m beside its last) gives each the visit in its turn."""
    arclengths, previous = [], 0.0
    for waypoint in waypoints_m:
        _, s, _ = closest_point_on_path(path, waypoint, arclength_range_m=(previous, np.inf))
        previous = float(s)
        arclengths.append(previous)
    return np.asarray(arclengths)


def _checkpoints_of(track, path: PathArrays, waypoint_arclength, spacing_m: float):
    """Arclengths, positions, headings and next waypoints of one track's checkpoints (NumPy)."""
    last_waypoint_s = float(waypoint_arclength[-1])
    count = int(math.floor((last_waypoint_s - spacing_m) / spacing_m + 1e-9))
    if count < 1:
        raise TrackBankError(
            f"track '{track.name}': guiding path reaches the last waypoint after "
            f"{last_waypoint_s:.2f} m, too short for a checkpoint every {spacing_m} m"
        )
    s = spacing_m * np.arange(1, count + 1)  # (C,)
    position = point_at_arclength(path, s)  # (C, 3)
    ahead = point_at_arclength(path, s + _HEADING_HALF_SPAN_M)
    behind = point_at_arclength(path, s - _HEADING_HALF_SPAN_M)
    heading = ahead - behind
    horizontal = np.linalg.norm(heading[:, :2], axis=-1)
    # A vertical piece of path has no heading: keep the track's start yaw there.
    yaw = np.where(horizontal > 1e-6, np.arctan2(heading[:, 1], heading[:, 0]),
                   float(track.start_yaw_rad))
    next_waypoint = np.sum(waypoint_arclength[None, :] <= s[:, None] + _PASSED_MARGIN_M, axis=-1)
    return position, yaw, next_waypoint


def build_track_bank(tracks: Sequence, checkpoint_spacing_m: float = 1.0) -> TrackBank:
    """Stack `tracks` (mjquad.track.Track objects of one scene) into a NumPy TrackBank."""
    tracks = list(tracks)
    if not tracks:
        raise TrackBankError("a track bank needs at least one track")
    scenes = sorted({str(track.scene) for track in tracks})
    if len(scenes) > 1:
        raise TrackBankError(f"tracks of one bank must share a scene, got scenes {scenes} "
                             f"for tracks {[track.name for track in tracks]}")
    k_max = max(len(track.waypoint_positions) for track in tracks)
    p_max = max(len(track.guiding_path) for track in tracks)

    waypoints, directions, tolerances, counts, paths, checkpoints, progress_limits = ([] for _ in range(7))
    for track in tracks:
        wp = np.asarray(track.waypoint_positions, dtype=np.float64)  # (K, 3)
        wd = np.asarray(track.waypoint_directions, dtype=np.float64)
        wd = wd / np.linalg.norm(wd, axis=-1, keepdims=True)
        wt = np.asarray(track.waypoint_tolerances_m, dtype=np.float64)  # (K,)
        pad = k_max - len(wp)
        waypoints.append(np.concatenate([wp, np.repeat(wp[-1:], pad, axis=0)]))
        directions.append(np.concatenate([wd, np.repeat(wd[-1:], pad, axis=0)]))
        tolerances.append(np.concatenate([wt, np.repeat(wt[-1:], pad)]))
        counts.append(len(wp))
        path_points = pad_path(np.asarray(track.guiding_path, dtype=np.float64), p_max)
        path = path_arrays(path_points)
        paths.append(path_points)
        waypoint_s = _waypoint_arclengths(path, wp)  # (K,)
        progress_limits.append(np.concatenate([waypoint_s, np.full(pad + 1, path.cum_len[-1])]))
        checkpoints.append(_checkpoints_of(track, path, waypoint_s, checkpoint_spacing_m))

    c_max = max(len(position) for position, _, _ in checkpoints)

    def pad_rows(rows, length):
        rows = np.asarray(rows)
        return np.concatenate([rows, np.repeat(rows[-1:], length - len(rows), axis=0)])

    path = path_arrays(np.stack(paths))
    return TrackBank(
        waypoint_positions_m=np.stack(waypoints),
        waypoint_directions=np.stack(directions),
        waypoint_tolerances_m=np.stack(tolerances),
        waypoint_count=np.asarray(counts, dtype=np.int32),
        progress_limit_m=np.stack(progress_limits),
        path=path,
        path_length_m=np.asarray(path.cum_len[:, -1]),
        checkpoint_spacing_m=np.asarray(float(checkpoint_spacing_m)),
        checkpoint_count=np.asarray([len(c[0]) for c in checkpoints], dtype=np.int32),
        checkpoint_position_m=np.stack([pad_rows(c[0], c_max) for c in checkpoints]),
        checkpoint_yaw_rad=np.stack([pad_rows(c[1], c_max) for c in checkpoints]),
        checkpoint_next_waypoint=np.stack(
            [pad_rows(c[2], c_max) for c in checkpoints]).astype(np.int32),
        start_position_m=np.stack([np.asarray(t.start_position, dtype=np.float64) for t in tracks]),
        start_yaw_rad=np.asarray([float(t.start_yaw_rad) for t in tracks]),
        start_velocity_mps=np.stack(
            [np.asarray(t.start_velocity, dtype=np.float64) for t in tracks]),
        train=np.asarray([bool(t.train) for t in tracks]),
        eval=np.asarray([bool(t.eval) for t in tracks]),
    )
