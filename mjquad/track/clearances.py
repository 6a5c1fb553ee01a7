"""The clearance margins: how far beyond the drone's collision radius r paths keep from obstacles.

Every clearance of planning, validation, the baselines and the procedural generators is
r (mjquad.quad.params.Platform.collision_radius_m, passed in by the caller) plus one of these
margins, or plus the track's own `clearance_m` where a track file gives one. Collision itself
is SDF < r (thesis eq. 3.19); validation asks for r, nothing more (mjquad.track.validate).

The values were fixed before the margins were named, as absolute clearances for the shipped
r = 0.25 m; each margin is that clearance minus 0.25, so the shipped tracks' planned paths and
the cached procedural variants are drawn with exactly the same numbers (0.25 + margin equals the
old constant in float64). Changing a margin changes planned paths and procedural variants: bump
the generators' CACHE_VERSION.
"""

from __future__ import annotations

# Shipped and user tracks without clearance_m: the guiding-path planner's search keeps
# r + this where space allows (r = 0.25: 0.40 m), dropping to r only where a waypoint sits in a
# narrower gap. It is room for the policy to stray from the path beside an obstacle, small
# enough that the office's door waypoints (0.48 m from their frames) keep it.
PLANNING_MARGIN_M = 0.15

# The polynomial baseline (mjquad.baselines.polynomial) adds knots where its minimum-snap
# trajectory comes closer than r + this (r = 0.25: 0.30 m). It is smaller than the planning
# margin because the trajectory is flown by a full-state SE(3) controller, not a policy that
# strays, and because it cuts the guiding path's corners: asking for the full planning margin
# would add knots (and slow the plan) where the path itself keeps little more.
TRAJECTORY_MARGIN_M = 0.05

# --- the procedural generators (mjquad.scene.random_forest, mjquad.scene.random_mixed) ---
# Obstacles whose surface comes within r + this of the start or a waypoint are removed
# (r = 0.25: 1.0 m), the way a gate sits in a clearing: every waypoint can be entered and left
# along its passing direction, so every seed's legs can be planned.
PROCEDURAL_WAYPOINT_MARGIN_M = 0.75
# The guiding path's search keeps r + this (r = 0.25: 0.6 m), half the narrowest gap between
# trunk surfaces that the distributions draw (min_gap_range_m starts at 1.2 m), so the search
# fits through any gap of the shipped drone's forests.
PROCEDURAL_PLANNING_MARGIN_M = 0.35
# Every segment of a procedural guiding path keeps r + this (r = 0.25: 0.35 m), off the
# collision boundary: the planner checks segments on its 0.2 m grid SDF, which the exact SDF
# undercuts by up to ~1 cm between samples (tests/test_forest_random.py), and a drone
# following the path keeps a few centimetres to spare.
PROCEDURAL_PATH_MARGIN_M = 0.10


def clearance_m(radius_m: float, track_clearance_m: float | None, default_margin_m: float) -> float:
    """r + the track's clearance_m, or r + default_margin_m for a track that gives none (m)."""
    margin_m = default_margin_m if track_clearance_m is None else track_clearance_m
    return radius_m + margin_m
