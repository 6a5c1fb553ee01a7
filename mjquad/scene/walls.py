"""Building blocks made of boxes: walls with openings, slabs with holes, gate frames."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mjquad.scene.mjcf import Geom, box, box_between


@dataclass(frozen=True)
class Opening:
    """A rectangular hole in a wall: centred `center_m` along the wall, `width_m` wide,
    from `bottom_m` to `top_m` above the wall's base."""

    center_m: float
    width_m: float
    bottom_m: float
    top_m: float


def wall(name: str, axis: str, fixed_m: float, start_m: float, end_m: float, base_m: float,
         height_m: float, thickness_m: float, material: str,
         openings: tuple[Opening, ...] = ()) -> list[Geom]:
    """A straight wall along `axis` ('x' or 'y') at the other coordinate `fixed_m`, from start_m
    to end_m, standing on base_m and height_m tall, with rectangular openings cut into it."""
    if axis not in ("x", "y"):
        raise ValueError(f"wall '{name}': axis must be 'x' or 'y', got {axis!r}")
    top_m = base_m + height_m

    def piece(index, along_lo, along_hi, z_lo, z_hi):
        if along_hi - along_lo < 1e-6 or z_hi - z_lo < 1e-6:
            return []
        across = (fixed_m - thickness_m / 2, fixed_m + thickness_m / 2)
        if axis == "x":
            lo, hi = (along_lo, across[0], z_lo), (along_hi, across[1], z_hi)
        else:
            lo, hi = (across[0], along_lo, z_lo), (across[1], along_hi, z_hi)
        return [box_between(f"{name}_{index}", lo, hi, material)]

    geoms: list[Geom] = []
    cursor = start_m
    for opening in sorted(openings, key=lambda o: o.center_m):
        left = opening.center_m - opening.width_m / 2
        right = opening.center_m + opening.width_m / 2
        if left < start_m - 1e-9 or right > end_m + 1e-9:
            raise ValueError(f"wall '{name}': opening at {opening.center_m} m does not fit in "
                             f"[{start_m}, {end_m}]")
        geoms += piece(len(geoms), cursor, left, base_m, top_m)
        geoms += piece(len(geoms), left, right, base_m, base_m + opening.bottom_m)
        geoms += piece(len(geoms), left, right, base_m + opening.top_m, top_m)
        cursor = right
    geoms += piece(len(geoms), cursor, end_m, base_m, top_m)
    return geoms


def slab_with_holes(name: str, lo_xy, hi_xy, z_bottom_m: float, thickness_m: float,
                    holes: list[tuple[tuple[float, float], tuple[float, float]]],
                    material: str, group: int = 0) -> list[Geom]:
    """A horizontal slab over [lo_xy, hi_xy] with rectangular holes ((x0, y0), (x1, y1)).

    The slab is cut along every hole edge into a grid of cells; cells outside all holes become
    boxes, merged along x into strips to keep the geom count small.
    """
    xs = sorted({lo_xy[0], hi_xy[0], *(h[0][0] for h in holes), *(h[1][0] for h in holes)})
    ys = sorted({lo_xy[1], hi_xy[1], *(h[0][1] for h in holes), *(h[1][1] for h in holes)})

    def in_hole(x, y):
        return any(h[0][0] < x < h[1][0] and h[0][1] < y < h[1][1] for h in holes)

    geoms: list[Geom] = []
    for j in range(len(ys) - 1):
        run_start = None
        for i in range(len(xs)):
            solid = i < len(xs) - 1 and not in_hole((xs[i] + xs[i + 1]) / 2,
                                                    (ys[j] + ys[j + 1]) / 2)
            if solid and run_start is None:
                run_start = xs[i]
            if not solid and run_start is not None:
                geoms.append(box_between(f"{name}_{len(geoms)}", (run_start, ys[j], z_bottom_m),
                                         (xs[i], ys[j + 1], z_bottom_m + thickness_m), material,
                                         group=group))
                run_start = None
    return geoms


def gate_frame(name: str, center, yaw_rad: float, inner_width_m: float, inner_height_m: float,
               bar_m: float, floor_m: float, material: str) -> list[Geom]:
    """A square racing gate: two posts from the floor, a top and a bottom bar.

    center (3,) is the middle of the opening (m); the gate's passing direction is the local x
    axis (yaw_rad about z), its bars span the local y axis.
    """
    cx, cy, cz = (float(v) for v in center)
    across = np.array([-np.sin(yaw_rad), np.cos(yaw_rad)])  # local y in the world
    half_w, half_h = inner_width_m / 2, inner_height_m / 2
    post_top = cz + half_h + bar_m
    geoms = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        x, y = np.array([cx, cy]) + sign * (half_w + bar_m / 2) * across
        geoms.append(box(f"{name}_{side}", (x, y, (floor_m + post_top) / 2),
                         (bar_m / 2, bar_m / 2, (post_top - floor_m) / 2), material, yaw_rad))
    for part, z in (("top", cz + half_h + bar_m / 2), ("bottom", cz - half_h - bar_m / 2)):
        geoms.append(box(f"{name}_{part}", (cx, cy, z), (bar_m / 2, half_w, bar_m / 2), material,
                         yaw_rad))
    return geoms
