"""Obstacles that change with the track: a padded set of vertical trunks per track of a bank.

The procedural forests of MjQuad-ForestRandom-v0 (mjquad.scene.random_forest) give every track
its own trunks, so the task cannot use one baked SDF grid for the scene. Their obstacles are
vertical capsules standing on the ground plane z = 0, and this module gives the exact signed
distance to the union of a track's trunks and the ground, per environment (each environment
reads the trunks of its current track). It is generic over the array module (numpy or
jax.numpy) and jittable.

Padding: tracks with fewer trunks than the bank's widest are padded with trunks of zero radius
far outside any flight volume (PADDING_XY_M), which neither the SDF minimum nor a ray within
range can reach.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np

# Where padding trunks stand (m): far beyond any flight volume and any ray range.
PADDING_XY_M = 1.0e4


class TrunkSet(NamedTuple):
    """T tracks' trunks, padded to M: vertical capsules from z = 0 to z = height_m."""

    xy_m: object  # (T, M, 2) axis positions
    radius_m: object  # (T, M)
    height_m: object  # () top of every trunk's axis (the cap adds the radius above it)

    @property
    def max_trunks(self) -> int:
        return int(self.radius_m.shape[-1])


def trunk_set(trunk_xy_m: Sequence, trunk_radius_m: Sequence, height_m: float,
              max_trunks: int | None = None) -> TrunkSet:
    """Stack per-track trunk arrays ((n_t, 2) and (n_t,)) into a padded TrunkSet (NumPy)."""
    counts = [len(radii) for radii in trunk_radius_m]
    width = max(counts + [1]) if max_trunks is None else int(max_trunks)
    if max(counts + [0]) > width:
        raise ValueError(f"a track has {max(counts)} trunks, more than max_trunks={width}")
    xy = np.full((len(counts), width, 2), PADDING_XY_M)
    radius = np.zeros((len(counts), width))
    for track, (centres, radii) in enumerate(zip(trunk_xy_m, trunk_radius_m)):
        xy[track, :len(radii)] = np.asarray(centres, dtype=np.float64).reshape(-1, 2)
        radius[track, :len(radii)] = np.asarray(radii, dtype=np.float64)
    return TrunkSet(xy, radius, np.asarray(float(height_m)))


def trunk_set_as(trunks, xp):
    """The per-track obstacle set (a TrunkSet, or any NamedTuple of arrays such as
    mjquad.task.mixed_obstacles.ObstacleSet) with every array converted by xp.asarray."""
    return type(trunks)(*(xp.asarray(value) for value in trunks))


def trunks_sdf(trunks: TrunkSet, track_id, points, xp=np):
    """Signed distance (m) of points (N, ..., 3) to environment n's track: the union of the
    ground half-space z < 0 and the trunks of track track_id[n] (track_id (N,) int).
    Returns (N, ...)."""
    points = xp.asarray(points)
    lead = points.shape[:-1]
    flat = points.reshape(lead[0], -1, 3)  # (N, P, 3)
    xy = trunks.xy_m[track_id]  # (N, M, 2)
    radius = trunks.radius_m[track_id][:, None, :]  # (N, 1, M)
    # Component by component: no (N, P, M, 2) temporaries.
    dx = flat[:, :, None, 0] - xy[:, None, :, 0]  # (N, P, M)
    dy = flat[:, :, None, 1] - xy[:, None, :, 1]
    z = flat[:, :, 2]  # (N, P)
    beyond_axis = xp.maximum(z - trunks.height_m, 0.0) + xp.minimum(z, 0.0)  # past an axis end
    distance = xp.sqrt(dx * dx + dy * dy + (beyond_axis * beyond_axis)[:, :, None]) - radius
    return xp.minimum(xp.min(distance, axis=-1), z).reshape(lead)
