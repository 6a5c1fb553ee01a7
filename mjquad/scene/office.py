"""Office: one floor of a building with a main hallway, a cross hallway, rooms and doors.

Layout (seen from above, the building is centred on the origin): a main hallway runs the full
length along x; a cross hallway runs the full width along y at a random x. They split the floor
into four wings; each wing is a row of rooms of random widths along the main hallway, each room
with a door onto it, and some neighbouring rooms joined by inner doors. Everything is boxes; the
ceiling is a box slab in geom group 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjquad.scene.mjcf import SceneDescription, box_between, ground_plane, CEILING_GROUP
from mjquad.scene.walls import Opening, wall


@dataclass(frozen=True)
class OfficeParams:
    """Parameters of a generated office floor (metres)."""

    size_x_m: float = 30.0
    """Outer length of the building along x."""
    size_y_m: float = 18.0
    """Outer width of the building along y."""
    wall_height_m: float = 3.0
    """Floor-to-ceiling height."""
    wall_thickness_m: float = 0.15
    hallway_width_range_m: tuple[float, float] = (1.5, 2.5)
    """Clear widths of the two hallways are drawn from this range."""
    room_width_range_m: tuple[float, float] = (3.0, 6.0)
    """Widths of rooms along the hallway are drawn from this range."""
    door_width_m: float = 1.0
    door_height_m: float = 2.2
    inner_door_probability: float = 0.5
    """Chance that two neighbouring rooms are joined by a door in their shared wall."""
    seed: int = 0
    sdf_resolution_m: float = 0.05


def split_into_rooms(rng, start_m: float, end_m: float, width_range_m) -> list[float]:
    """Partition [start_m, end_m] into room widths from width_range_m; returns the cut points."""
    cuts = [start_m]
    lo, hi = width_range_m
    while end_m - cuts[-1] > hi:
        width = rng.uniform(lo, hi)
        if end_m - (cuts[-1] + width) < lo:  # the remainder would be too small for a room
            width = (end_m - cuts[-1]) / 2
        cuts.append(cuts[-1] + width)
    cuts.append(end_m)
    return cuts


def generate_office(params: OfficeParams = OfficeParams(), name: str = "office") -> SceneDescription:
    """An office scene description from its parameters (deterministic for a given seed)."""
    rng = np.random.default_rng(params.seed)
    t, h = params.wall_thickness_m, params.wall_height_m
    half_x, half_y = params.size_x_m / 2, params.size_y_m / 2
    main_width = rng.uniform(*params.hallway_width_range_m)
    cross_width = rng.uniform(*params.hallway_width_range_m)
    cross_x = rng.uniform(-half_x / 3, half_x / 3)
    door = lambda center: Opening(center, params.door_width_m, 0.0, params.door_height_m)  # noqa: E731

    geoms = [ground_plane(half_x + 3, half_y + 3)]
    # Outer walls: the building shell, on the outside of the flight volume.
    geoms += wall("outer_south", "x", -half_y - t / 2, -half_x - t, half_x + t, 0.0, h, t, "wall")
    geoms += wall("outer_north", "x", half_y + t / 2, -half_x - t, half_x + t, 0.0, h, t, "wall")
    geoms += wall("outer_west", "y", -half_x - t / 2, -half_y, half_y, 0.0, h, t, "wall")
    geoms += wall("outer_east", "y", half_x + t / 2, -half_y, half_y, 0.0, h, t, "wall")

    hall_y = main_width / 2 + t / 2  # centre line of the main hallway's walls
    cross_lo, cross_hi = cross_x - cross_width / 2 - t / 2, cross_x + cross_width / 2 + t / 2
    wings = {"west": (-half_x, cross_lo - t / 2), "east": (cross_hi + t / 2, half_x)}
    for side, sign in (("south", -1.0), ("north", 1.0)):
        room_lo, room_hi = sorted((sign * (hall_y + t / 2), sign * half_y))
        for wing, (x_start, x_end) in wings.items():
            cuts = split_into_rooms(rng, x_start, x_end, params.room_width_range_m)
            doors = [door(rng.uniform(a + params.door_width_m / 2 + 0.2,
                                      b - params.door_width_m / 2 - 0.2))
                     for a, b in zip(cuts[:-1], cuts[1:])]
            geoms += wall(f"hall_{side}_{wing}", "x", sign * hall_y, x_start, x_end, 0.0, h, t,
                          "wall", tuple(doors))
            for index, cut in enumerate(cuts[1:-1], start=1):
                openings = ()
                if rng.uniform() < params.inner_door_probability:
                    openings = (door(rng.uniform(room_lo + 0.8, room_hi - 0.8)),)
                geoms += wall(f"room_{side}_{wing}_{index}", "y", cut, room_lo, room_hi, 0.0, h,
                              t, "wall", openings)
        # The cross hallway's walls close the wings towards it.
        geoms += wall(f"cross_{side}_west", "y", cross_lo, room_lo, room_hi, 0.0, h, t, "wall")
        geoms += wall(f"cross_{side}_east", "y", cross_hi, room_lo, room_hi, 0.0, h, t, "wall")
    geoms.append(box_between("ceiling", (-half_x - t, -half_y - t, h),
                             (half_x + t, half_y + t, h + 0.2), "ceiling", group=CEILING_GROUP))
    return SceneDescription(
        name=name,
        geoms=tuple(geoms),
        flight_bounds_lo=(-half_x, -half_y, 0.0),
        flight_bounds_hi=(half_x, half_y, h),
        sdf_resolution_m=params.sdf_resolution_m,
        comment=(f"generated by mjquad.scene.office with {params}; main hallway "
                 f"{main_width:.2f} m, cross hallway {cross_width:.2f} m at x={cross_x:.2f} m"),
    )
