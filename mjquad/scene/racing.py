"""Drone racing: a two-story arena with gate frames on both levels and openings in the middle
floor, so tracks can climb or dive vertically through a gap.

The arena is a walled hall centred on the origin. A floor slab at story_height_m splits it into
two levels; rectangular openings are cut into that slab, and gates (square frames of boxes) stand
on both levels. A few box pillars hold the slab. The roof is a plane in geom group 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjquad.scene.mjcf import SceneDescription, box_between, ceiling_plane, ground_plane
from mjquad.scene.walls import gate_frame, slab_with_holes, wall


@dataclass(frozen=True)
class RacingParams:
    """Parameters of a generated racing arena (metres)."""

    size_x_m: float = 30.0
    """Inner length of the hall along x."""
    size_y_m: float = 20.0
    """Inner width of the hall along y."""
    story_height_m: float = 4.0
    """Height of each story; the middle slab's top is at story_height_m + slab_thickness_m."""
    slab_thickness_m: float = 0.3
    opening_count: int = 2
    """Number of rectangular openings in the middle slab."""
    opening_size_m: tuple[float, float] = (3.0, 3.0)
    """Size (x, y) of each opening."""
    gates_per_story: int = 4
    gate_inner_size_m: float = 1.6
    """Clear width and height of the gates' square openings."""
    gate_bar_m: float = 0.12
    """Thickness of the gate frames' bars."""
    gate_center_height_m: float = 1.6
    """Height of a gate opening's centre above the story's floor."""
    pillar_half_size_m: float = 0.3
    min_feature_gap_m: float = 3.0
    """Minimum free distance between gates, openings and pillars on a story."""
    seed: int = 0
    sdf_resolution_m: float = 0.1


def _place(rng, count, half_extent, radius_m, taken, gap_m, attempts=2000):
    """Centres (count, 2) of discs of radius_m, at least gap_m from each other and from `taken`
    (a list of (centre (2,), radius)), inside the rectangle of half extents half_extent."""
    placed = []
    for _ in range(attempts):
        if len(placed) == count:
            break
        centre = rng.uniform(-half_extent + radius_m, half_extent - radius_m)
        if all(np.linalg.norm(centre - c) - r - radius_m >= gap_m for c, r in taken + placed):
            placed.append((centre, radius_m))
    if len(placed) < count:
        raise ValueError(f"racing: could not place {count} features of radius {radius_m} m with "
                         f"gap {gap_m} m; enlarge the hall or lower the counts")
    return placed


def generate_racing(params: RacingParams = RacingParams(), name: str = "racing") -> SceneDescription:
    """A racing arena scene description from its parameters (deterministic for a given seed)."""
    rng = np.random.default_rng(params.seed)
    half = np.array([params.size_x_m, params.size_y_m]) / 2
    story, slab = params.story_height_m, params.slab_thickness_m
    top_m = 2 * story + slab
    wall_t = 0.3
    geoms = [ground_plane(half[0] + 5, half[1] + 5)]
    geoms += wall("wall_south", "x", -half[1] - wall_t / 2, -half[0] - wall_t, half[0] + wall_t,
                  0.0, top_m, wall_t, "structure")
    geoms += wall("wall_north", "x", half[1] + wall_t / 2, -half[0] - wall_t, half[0] + wall_t,
                  0.0, top_m, wall_t, "structure")
    geoms += wall("wall_west", "y", -half[0] - wall_t / 2, -half[1], half[1], 0.0, top_m, wall_t,
                  "structure")
    geoms += wall("wall_east", "y", half[0] + wall_t / 2, -half[1], half[1], 0.0, top_m, wall_t,
                  "structure")

    opening_radius = float(np.linalg.norm(params.opening_size_m)) / 2
    # Openings and pillars stay clear of the walls by the feature gap.
    inner = half - params.min_feature_gap_m / 2
    openings = _place(rng, params.opening_count, inner, opening_radius, [],
                      params.min_feature_gap_m)
    pillar_radius = params.pillar_half_size_m * np.sqrt(2)
    pillars = _place(rng, 4, inner, pillar_radius, openings, params.min_feature_gap_m)
    holes = [(tuple(c - np.asarray(params.opening_size_m) / 2),
              tuple(c + np.asarray(params.opening_size_m) / 2)) for c, _ in openings]
    geoms += slab_with_holes("slab", -half, half, story, slab, holes, "structure")
    for index, (centre, _) in enumerate(pillars):
        s = params.pillar_half_size_m
        geoms.append(box_between(f"pillar_{index}", (centre[0] - s, centre[1] - s, 0.0),
                                 (centre[0] + s, centre[1] + s, story), "structure"))

    gate_radius = params.gate_inner_size_m / 2 + params.gate_bar_m
    for level, floor_m in enumerate((0.0, story + slab)):
        taken = openings + pillars if level == 0 else list(openings)
        gates = _place(rng, params.gates_per_story, inner, gate_radius, taken,
                       params.min_feature_gap_m)
        for index, (centre, _) in enumerate(gates):
            yaw = rng.uniform(-np.pi, np.pi)
            geoms += gate_frame(f"gate_{level}_{index}",
                                (centre[0], centre[1], floor_m + params.gate_center_height_m),
                                yaw, params.gate_inner_size_m, params.gate_inner_size_m,
                                params.gate_bar_m, floor_m, "gate")
    geoms.append(ceiling_plane(half[0] + 1, half[1] + 1, top_m))
    return SceneDescription(
        name=name,
        geoms=tuple(geoms),
        flight_bounds_lo=(-half[0], -half[1], 0.0),
        flight_bounds_hi=(half[0], half[1], top_m),
        sdf_resolution_m=params.sdf_resolution_m,
        comment=(f"generated by mjquad.scene.racing with {params}; openings at "
                 + ", ".join(f"({c[0]:.2f}, {c[1]:.2f})" for c, _ in openings)),
    )
