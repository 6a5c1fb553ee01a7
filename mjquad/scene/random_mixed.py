"""Procedural mixed worlds with a track each: the training distributions of MjQuad-MixedRandom,
MjQuad-MixedTurns, MjQuad-MixedIndoor and MjQuad-MixedHallways.

A variant is drawn from one integer seed in a local frame whose +x is the direction of travel,
then turned as a whole (obstacles, track, guiding path) by a uniform yaw about world z, so a
variant may be flown in any direction. In the local frame, on a `length_m` x `width_m` patch:

- trunks: capsules of varied radius placed by dart throwing where they cross
  `reference_height_m` (mjquad.scene.forest.place_trunks: the gap rule holds at flight height),
  each leaning by a tilt uniform in [0, max_tilt_deg] towards a uniform azimuth, its axis
  running from the ground to `trunk_top_m`; densities from sparse to dense, per variant;
- the floor z = 0 and, for `ceiling_probability` of the variants, a ceiling plane
  `ceiling_gap_range_m` above the highest of the start and the waypoints;
- boxes, axis-aligned in the local frame (so turned by the variant's yaw): for
  `wall_probability` of the variants 1-2 walls across the patch, each four boxes around a
  rectangular opening near where a leg of the track crosses it; for `gate_probability` 1-2
  gates, square frames of four bars centred on a waypoint and facing its horizontal passing
  direction; free-standing blocks on the ground at `block_density_range_per_m2`;
- a track: a start near the patch's -x end and 2-6 waypoints towards its +x end at random
  lateral offsets and heights (`altitude_range_m`), each passed along the direction from the
  previous point; or, for `turning_probability` of the variants (0 here, 0.7 in TURNING, the
  distribution of MjQuad-MixedTurns), 4-8 waypoints that swing from one long side of the patch
  to the other at right angles or in a zig-zag, with a tolerance of `turn_tolerance_range_m`
  (INDOOR, the distribution of MjQuad-MixedIndoor, draws those in rooms: doors, columns,
  furniture and a ceiling on the office's measures; HALLWAYS, of MjQuad-MixedHallways, also
  lines `corridor_probability` of the right-angle tracks' legs with hallways, `_corridor`).
  Obstacles whose surface comes closer than the drone's collision radius plus
  `waypoint_margin_m` to the start or a waypoint are removed (gates and hallways excepted).

The guiding path is planned in the local frame (mjquad.track.planner) on a grid SDF of the
variant (`planning_sdf`), then turned with the rest; a seed whose track cannot be planned draws
again from a derived seed, so every seed yields a variant. The obstacles are a
mjquad.task.mixed_obstacles.TrackObstacles in the world frame: the task's analytic SDF and both
backends' depth rays (mjquad.backends.obstacle_rays) read them.

Drawing and planning a variant takes 0.43 s on one core on average (0.05-0.93 s over seeds
0-11, mostly the planner), so drawn variants are kept in a per-machine cache (`cache_dir`), one
atomic file per seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from mjquad.fileio import UnreadableFileError, atomic_write, read_npz
from mjquad.scene.forest import ForestParams, place_trunks
from mjquad.scene.random_forest import (cached_track, collision_radius_or_shipped,
                                        draw_track_points)
from mjquad.scene.mjcf import SceneDescription, ground_plane
from mjquad.scene.variant_cache import cache_folder, fill_cache, first_plannable, through_cache
from mjquad.sdf.bake import BakeParams, grid_layout
from mjquad.sdf.grid import SDFGrid
from mjquad.task.mixed_obstacles import TrackObstacles, box_distances, capsule_distances
from mjquad.track import clearances
from mjquad.track.planner import PlannerSettings, plan_guiding_path
from mjquad.track.schema import Track

SCENE_NAME = "mixed_random"
# Boxes of one hallway at most: each side wall in at most two pieces around a door (or three
# when both doors are on one side, the other side then whole), and a wall across either end.
CORRIDOR_MAX_BOXES = 6
# Part of the cache key: raise it whenever the drawing of a variant changes.
CACHE_VERSION = 2


@dataclass(frozen=True)
class MixedDistribution:
    """Ranges the obstacles and the track of a variant are drawn from (metres, degrees)."""

    length_m: float = 30.0  # local patch extent along the direction of travel, centred on 0
    width_m: float = 14.0  # and across it
    density_range_per_m2: tuple = (0.005, 0.08)  # trunks per m^2, sparse to dense
    radius_low_range_m: tuple = (0.08, 0.2)  # each variant's thinnest trunk radius
    radius_high_range_m: tuple = (0.2, 0.5)  # and its thickest
    min_gap_range_m: tuple = (1.2, 2.5)  # free distance between trunk surfaces at the
    reference_height_m: float = 2.5  # height where the gap rule holds
    max_tilt_deg: float = 25.0  # trunk axis from vertical
    trunk_top_m: float = 9.0  # trunk axes run from z = 0 to this height (above the volume)
    flight_ceiling_m: float = 8.0  # top of the flight volume
    ceiling_probability: float = 0.5  # share of variants with a ceiling plane
    ceiling_gap_range_m: tuple = (2.5, 3.0)  # ceiling above the highest track point
    waypoint_count_range: tuple = (2, 6)  # inclusive
    altitude_range_m: tuple = (1.0, 4.0)  # of the start and the waypoints
    lateral_margin_m: float = 2.5  # waypoints keep this from the patch's long sides
    end_margin_m: float = 3.0  # start and last waypoint keep this from its short sides
    waypoint_tolerance_m: float = 1.0
    # Beyond the collision radius, the forests' margins (mjquad.track.clearances says why these
    # values): obstacle surface to start / waypoint, at least; the guiding path's search; every
    # guiding-path segment.
    waypoint_margin_m: float = clearances.PROCEDURAL_WAYPOINT_MARGIN_M
    planner_margin_m: float = clearances.PROCEDURAL_PLANNING_MARGIN_M
    planner_min_margin_m: float = clearances.PROCEDURAL_PATH_MARGIN_M
    planner_resolution_m: float = 0.2
    # The planning grid holds exact distances up to this (m); beyond, it reads this value. Above
    # the planner's preferred clearance (2 x its clearance), so the plan does not change.
    planning_sdf_cap_m: float = 2.0
    # --- boxes (axis-aligned in the local frame, so turned by the variant's yaw) ---
    wall_probability: float = 0.5  # share of variants with walls across the patch
    max_walls: int = 2  # 1..max_walls walls, each across a leg of the track
    wall_thickness_range_m: tuple = (0.2, 0.4)
    opening_width_range_m: tuple = (1.6, 3.0)  # the rectangular hole of a wall
    opening_height_range_m: tuple = (1.6, 2.5)
    opening_jitter_m: float = 0.5  # hole centre off the straight leg, at most
    gate_probability: float = 0.5  # share of variants with gates on waypoints
    max_gates: int = 2
    gate_inner_half_range_m: tuple = (0.8, 1.1)  # half side of the square opening
    gate_bar_half_m: float = 0.1  # half thickness of a bar, across and along the path
    block_density_range_per_m2: tuple = (0.0, 0.01)  # free-standing boxes on the ground
    block_half_range_m: tuple = (0.3, 1.5)  # half sides in x and y
    block_height_range_m: tuple = (0.5, 4.0)
    # --- turning tracks (none in MjQuad-MixedRandom; MjQuad-MixedTurns draws TURNING) ---
    turning_probability: float = 0.0  # share of variants whose track turns sharply
    turn_waypoint_count_range: tuple = (4, 8)  # inclusive
    square_turn_probability: float = 0.5  # of those: right-angle turns, else a zig-zag
    turn_tolerance_range_m: tuple = (0.3, 1.0)  # their waypoint tolerance, one per variant
    min_wall_leg_m: float = 1.5  # a wall crosses only a leg that advances this far along x
    # --- hallways (none but in HALLWAYS, the distribution of MjQuad-MixedHallways) ---
    corridor_probability: float = 0.0  # share of the turning tracks that get hallways
    max_corridors: int = 3  # hallways along 1..max_corridors legs, no two of them adjacent
    corridor_width_range_m: tuple = (1.8, 2.6)  # between the wall surfaces
    corridor_opening_range_m: tuple = (1.0, 1.6)  # the side door where the track enters or leaves
    min_corridor_leg_m: float = 2.0  # a hallway lines only a leg at least this long

    @property
    def max_capsules(self) -> int:
        """Upper bound of a variant's trunk count (the padded size of the capsule arrays)."""
        return int(math.ceil(self.density_range_per_m2[1] * self.length_m * self.width_m))

    @property
    def max_boxes(self) -> int:
        """Upper bound of a variant's box count (the padded size of the box arrays)."""
        blocks = int(math.ceil(self.block_density_range_per_m2[1] * self.length_m * self.width_m))
        # A kind of box that a distribution never draws takes no padded slots (no rays cast at it).
        gates = 4 * self.max_gates if self.gate_probability > 0 else 0
        hallways = CORRIDOR_MAX_BOXES * self.max_corridors if self.corridor_probability > 0 else 0
        return 4 * self.max_walls + gates + blocks + hallways

    @property
    def local_lo(self) -> np.ndarray:
        return np.array([-self.length_m / 2, -self.width_m / 2, 0.0])

    @property
    def local_hi(self) -> np.ndarray:
        return np.array([self.length_m / 2, self.width_m / 2, self.flight_ceiling_m])

    @property
    def world_half_m(self) -> float:
        """Half side of the world's flight square: holds the patch turned by any yaw."""
        return float(math.ceil(math.hypot(self.length_m / 2, self.width_m / 2)) + 0.5)

    @property
    def bounds_lo(self) -> np.ndarray:
        return np.array([-self.world_half_m, -self.world_half_m, 0.0])

    @property
    def bounds_hi(self) -> np.ndarray:
        return np.array([self.world_half_m, self.world_half_m, self.flight_ceiling_m])


class MixedVariant(NamedTuple):
    """One drawn world with its track (world frame)."""

    seed: int
    obstacles: TrackObstacles
    track: Track
    yaw_rad: float  # the turn from the local frame to the world
    density_per_m2: float  # drawn target trunk density (the placed count may be lower)
    gate_waypoints: tuple = ()  # indices of the waypoints that sit in a gate


def _uniform(rng, bounds) -> float:
    return float(rng.uniform(bounds[0], bounds[1]))


def _yaw_matrix(yaw_rad: float) -> np.ndarray:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _draw_trunks(rng, d: MixedDistribution):
    """Trunk axes (start (n, 3) on the ground, end (n, 3) at trunk_top_m) and radii (n,), and
    the drawn density."""
    density = _uniform(rng, d.density_range_per_m2)
    radius_range = (_uniform(rng, d.radius_low_range_m), _uniform(rng, d.radius_high_range_m))
    params = ForestParams(size_x_m=d.length_m, size_y_m=d.width_m, density_per_m2=density,
                          trunk_radius_range_m=radius_range,
                          min_gap_m=_uniform(rng, d.min_gap_range_m),
                          trunk_height_m=d.trunk_top_m, flight_ceiling_m=d.flight_ceiling_m,
                          seed=int(rng.integers(2**31)))
    crossing_xy, radii = place_trunks(params)  # where the axes cross reference_height_m
    count = len(radii)
    tilt = np.radians(rng.uniform(0.0, d.max_tilt_deg, count))
    azimuth = rng.uniform(-np.pi, np.pi, count)
    lean = np.tan(tilt)[:, None] * np.stack([np.cos(azimuth), np.sin(azimuth)], -1)  # per m up
    crossing = np.concatenate([crossing_xy, np.full((count, 1), d.reference_height_m)], -1)
    start = crossing.copy()
    start[:, :2] -= lean * d.reference_height_m
    start[:, 2] = 0.0
    end = crossing.copy()
    end[:, :2] += lean * (d.trunk_top_m - d.reference_height_m)
    end[:, 2] = d.trunk_top_m
    return start, end, radii, density


def _draw_turning_points(rng, d: MixedDistribution):
    """Start (3,), waypoints (K, 3) of a track that turns sharply, from the patch's -x end
    to its +x end, swinging from one long side to the other: either right-angle turns (legs
    alternately straight across the patch and straight along it, as in corridors and rooms)
    or a zig-zag (every leg crosses the patch at a slant; turns of up to ~150 degrees)."""
    count = int(rng.integers(d.turn_waypoint_count_range[0], d.turn_waypoint_count_range[1] + 1))
    x_start = -d.length_m / 2 + d.end_margin_m
    x_end = d.length_m / 2 - d.end_margin_m
    half_y = d.width_m / 2 - d.lateral_margin_m
    side = rng.choice([-1.0, 1.0])
    start = np.array([x_start, side * _uniform(rng, (0.5, 1.0)) * half_y,
                      _uniform(rng, d.altitude_range_m)])
    zs = rng.uniform(d.altitude_range_m[0], d.altitude_range_m[1], count)
    if rng.uniform() < d.square_turn_probability:
        # Even waypoints end a leg across the patch, odd ones a leg along it.
        advances = (count + 1) // 2
        step = (x_end - x_start) / advances
        x, y, points = x_start, start[1], []
        for index in range(count):
            if index % 2 == 0:
                side = -side
                y = side * _uniform(rng, (0.5, 1.0)) * half_y
            else:
                x = x + step * _uniform(rng, (0.7, 1.0))
            points.append([x, y])
        xy = np.array(points)
    else:
        spacing = (x_end - x_start) / count
        xs = x_start + spacing * (np.arange(1, count + 1) - rng.uniform(0.0, 0.3, count))
        sides = -side * (-1.0) ** np.arange(count)  # alternate, starting on the far side
        xy = np.stack([xs, sides * rng.uniform(0.5, 1.0, count) * half_y], axis=-1)
    return start, np.concatenate([xy, zs[:, None]], axis=-1)


def _wall_boxes(rng, d: MixedDistribution, start, waypoints, top_m, legs=None):
    """Boxes (centres (n, 3), half sizes (n, 3)) of walls across the patch, each at the middle
    of a leg (one of `legs`, default all), with a rectangular opening near where the straight
    leg crosses it: four boxes around the hole (below, above, either side)."""
    if rng.uniform() >= d.wall_probability:
        return np.zeros((0, 3)), np.zeros((0, 3))
    points = np.vstack([start, waypoints])
    legs = np.arange(len(waypoints)) if legs is None else np.asarray(legs)
    if len(legs) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    legs = rng.permutation(legs)[:int(rng.integers(1, d.max_walls + 1))]
    centres, halves = [], []
    half_w = d.width_m / 2
    for leg in legs:
        a, b = points[leg], points[leg + 1]
        middle = 0.5 * (a + b) + np.concatenate([[0.0], rng.uniform(-1, 1, 2)
                                                 * d.opening_jitter_m])
        thick = 0.5 * _uniform(rng, d.wall_thickness_range_m)
        hole_w = 0.5 * _uniform(rng, d.opening_width_range_m)
        hole_h = 0.5 * _uniform(rng, d.opening_height_range_m)
        y0, y1 = np.clip(middle[1] + np.array([-hole_w, hole_w]), -half_w + 0.3, half_w - 0.3)
        z0, z1 = max(middle[2] - hole_h, 0.3), min(middle[2] + hole_h, top_m - 0.3)
        x = middle[0]
        for (ylo, yhi), (zlo, zhi) in (((-half_w, half_w), (0.0, z0)),
                                       ((-half_w, half_w), (z1, top_m)),
                                       ((-half_w, y0), (z0, z1)), ((y1, half_w), (z0, z1))):
            if yhi - ylo > 1e-3 and zhi - zlo > 1e-3:
                centres.append([x, 0.5 * (ylo + yhi), 0.5 * (zlo + zhi)])
                halves.append([thick, 0.5 * (yhi - ylo), 0.5 * (zhi - zlo)])
    return np.array(centres).reshape(-1, 3), np.array(halves).reshape(-1, 3)


def _gate_boxes(rng, d: MixedDistribution, waypoints, directions):
    """Square frames of four bars (centres, half sizes, yaws) centred on some waypoints, facing
    the horizontal passing direction; a bottom bar below the ground is left out. Returns the
    boxes and the gated waypoint indices."""
    if rng.uniform() >= d.gate_probability:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), ()
    count = int(rng.integers(1, d.max_gates + 1))
    gated = tuple(sorted(int(i) for i in rng.permutation(len(waypoints))[:count]))
    centres, halves, yaws = [], [], []
    t = d.gate_bar_half_m
    for index in gated:
        inner = _uniform(rng, d.gate_inner_half_range_m)
        yaw = float(np.arctan2(directions[index, 1], directions[index, 0]))
        across = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        up = np.array([0.0, 0.0, 1.0])
        wp = waypoints[index]
        bars = [(wp + (inner + t) * up, [t, inner + 2 * t, t]),
                (wp - (inner + t) * up, [t, inner + 2 * t, t]),
                (wp + (inner + t) * across, [t, t, inner]),
                (wp - (inner + t) * across, [t, t, inner])]
        for centre, half in bars:
            if centre[2] + half[2] > 0.0:
                centres.append(centre)
                halves.append(half)
                yaws.append(yaw)
    return (np.array(centres).reshape(-1, 3), np.array(halves).reshape(-1, 3), np.array(yaws),
            gated)


def _corridor_boxes(rng, d: MixedDistribution, points, top_m):
    """Boxes (centres (n, 3), half sizes (n, 3)) of hallways along some legs of a track whose legs
    run straight across or along the patch (the right-angle turning tracks): of the legs at
    least min_corridor_leg_m long and parallel to an axis, 1..max_corridors, no two adjacent,
    each get a hallway (see _corridor)."""
    deltas = np.diff(points[:, :2], axis=0)
    lengths = np.linalg.norm(deltas, axis=-1)
    aligned = np.min(np.abs(deltas), axis=-1) == 0.0  # one coordinate unchanged, exactly
    legs = np.flatnonzero(aligned & (lengths >= d.min_corridor_leg_m))
    count = int(rng.integers(1, d.max_corridors + 1))
    chosen: list[int] = []
    for leg in rng.permutation(legs):
        if len(chosen) < count and leg - 1 not in chosen and leg + 1 not in chosen:
            chosen.append(int(leg))
    boxes = [_corridor(rng, d, points, leg, top_m) for leg in sorted(chosen)]
    centres = [centre for leg_centres, _ in boxes for centre in leg_centres]
    halves = [half for _, leg_halves in boxes for half in leg_halves]
    return np.array(centres).reshape(-1, 3), np.array(halves).reshape(-1, 3)


def _corridor(rng, d: MixedDistribution, points, leg: int, top_m):
    """The walls of one hallway along leg `leg` (points[leg] to points[leg + 1], parallel to an
    axis), from the floor to top_m: two side walls, their surfaces half a width from the leg,
    from half a width behind its start to half a width past its end, and a wall across each end.
    Where the previous leg comes in and the next one leaves, sideways at right angles, the side
    wall they pass has a door centred on the turn point; the last leg's far end stays open. So a
    drone that overshoots the turn at its end meets the wall half a hallway's width past it, as
    at the office's junctions and side doors. Returns (centres, half sizes) lists."""
    a, b = points[leg], points[leg + 1]
    along = (b - a)[:2]
    length = float(np.linalg.norm(along))
    u = along / length
    n = np.array([-u[1], u[0]])
    half_width = 0.5 * _uniform(rng, d.corridor_width_range_m)
    thick = 0.5 * _uniform(rng, d.wall_thickness_range_m)
    doors = {-1.0: [], 1.0: []}  # per side: (centre along the leg, half width) of its doors
    open_ends = {"back": False, "front": leg + 1 == len(points) - 1}
    for end, turn, other in (("back", a, points[leg - 1] if leg > 0 else None),
                             ("front", b, points[leg + 2] if leg + 2 < len(points) else None)):
        if other is None:
            continue
        side = float(np.sign(np.dot(other[:2] - turn[:2], n)))
        if side == 0.0:  # the neighbouring leg goes on straight: an open end instead of a door
            open_ends[end] = True
        else:
            doors[side].append((0.0 if end == "back" else length,
                                0.5 * _uniform(rng, d.corridor_opening_range_m)))
    lo, hi = -half_width - 2 * thick, length + half_width + 2 * thick
    pieces = []  # (along from, along to, lateral centre, lateral half)
    for side, side_doors in doors.items():
        start = lo
        for centre, half in sorted(side_doors):
            pieces.append((start, centre - half, side * (half_width + thick), thick))
            start = centre + half
        pieces.append((start, hi, side * (half_width + thick), thick))
    for end, position in (("back", -half_width - thick), ("front", length + half_width + thick)):
        if not open_ends[end]:
            pieces.append((position - thick, position + thick, 0.0, half_width + 2 * thick))
    centres, halves = [], []
    for first, last, lateral, lateral_half in pieces:
        if last - first <= 1e-3:
            continue
        middle = a[:2] + u * 0.5 * (first + last) + n * lateral
        along_half = 0.5 * (last - first)
        half_xy = [along_half, lateral_half] if u[0] != 0.0 else [lateral_half, along_half]
        centres.append([middle[0], middle[1], 0.5 * top_m])
        halves.append([half_xy[0], half_xy[1], 0.5 * top_m])
    return centres, halves


def _block_boxes(rng, d: MixedDistribution):
    """Free-standing boxes on the ground, axis-aligned in the local frame."""
    area = d.length_m * d.width_m
    count = int(round(_uniform(rng, d.block_density_range_per_m2) * area))
    half_xy = rng.uniform(*d.block_half_range_m, (count, 2))
    height = rng.uniform(*d.block_height_range_m, count)
    xy = rng.uniform(d.local_lo[:2], d.local_hi[:2], (count, 2))
    centres = np.concatenate([xy, 0.5 * height[:, None]], -1)
    return centres, np.concatenate([half_xy, 0.5 * height[:, None]], -1)


def _clear_points(obstacles: TrackObstacles, points, clearance_m) -> TrackObstacles:
    """Without the capsules and boxes whose surface comes within clearance_m of a point."""
    capsule_gap = capsule_distances(points[:, None, :], obstacles.capsule_start_m[None],
                                    obstacles.capsule_end_m[None],
                                    obstacles.capsule_radius_m[None])[:, 0, :]  # (P, c)
    yaw = obstacles.box_yaw_rad
    box_gap = box_distances(points[:, None, :], obstacles.box_centre_m[None],
                            obstacles.box_half_m[None],
                            np.stack([np.cos(yaw), np.sin(yaw)], -1)[None])[:, 0, :]  # (P, b)
    keep_c = np.all(capsule_gap >= clearance_m, axis=0)
    keep_b = np.all(box_gap >= clearance_m, axis=0)
    return obstacles._replace(
        capsule_start_m=obstacles.capsule_start_m[keep_c],
        capsule_end_m=obstacles.capsule_end_m[keep_c],
        capsule_radius_m=obstacles.capsule_radius_m[keep_c],
        box_centre_m=obstacles.box_centre_m[keep_b], box_half_m=obstacles.box_half_m[keep_b],
        box_yaw_rad=obstacles.box_yaw_rad[keep_b])


def planning_sdf(obstacles: TrackObstacles, d: MixedDistribution,
                 source_hash: str = SCENE_NAME) -> SDFGrid:
    """The variant's SDF (local frame) on a grid at planner_resolution_m over the patch, for the
    guiding-path planner: exact where below planning_sdf_cap_m, that value elsewhere. Each
    obstacle is evaluated only on the grid block within the cap of it, which makes the grid
    cost ~ obstacles x block instead of obstacles x grid."""
    spacing = d.planner_resolution_m
    origin, shape = grid_layout(d.local_lo, d.local_hi,
                                BakeParams(resolution_m=spacing, padding_m=0.4))
    axes = [origin[i] + spacing * np.arange(shape[i]) for i in range(3)]
    ceiling = math.inf if obstacles.ceiling_m is None else obstacles.ceiling_m
    z = axes[2][None, None, :]
    values = np.broadcast_to(np.minimum(np.minimum(z, ceiling - z), d.planning_sdf_cap_m),
                             shape).copy()
    reach = d.planning_sdf_cap_m

    def update(lo, hi, distance):
        """values = min(values, distance(points)) on the cells within [lo, hi] (3,)."""
        first = np.clip(np.floor((lo - origin) / spacing).astype(int), 0, shape)
        last = np.clip(np.ceil((hi - origin) / spacing).astype(int) + 1, 0, shape)
        if np.any(last <= first):
            return
        block = np.stack(np.meshgrid(*(axes[i][first[i]:last[i]] for i in range(3)),
                                     indexing="ij"), axis=-1)  # (bx, by, bz, 3)
        view = values[first[0]:last[0], first[1]:last[1], first[2]:last[2]]
        np.minimum(view, distance(block), out=view)

    for a, b, r in zip(obstacles.capsule_start_m, obstacles.capsule_end_m,
                       obstacles.capsule_radius_m):
        margin = r + reach
        update(np.minimum(a, b) - margin, np.maximum(a, b) + margin,
               lambda p: capsule_distances(p, a[None], b[None], np.array([r]))[..., 0])
    for c, h, yaw in zip(obstacles.box_centre_m, obstacles.box_half_m, obstacles.box_yaw_rad):
        extent = np.abs(_yaw_matrix(yaw)) @ h + reach  # the turned box's bounding half sizes
        cos_sin = np.array([[math.cos(yaw), math.sin(yaw)]])
        update(c - extent, c + extent,
               lambda p: box_distances(p, c[None], h[None], cos_sin)[..., 0])
    return SDFGrid(values=values, origin=origin, spacing_m=spacing, source_hash=source_hash)


def _turned(obstacles: TrackObstacles, rotation: np.ndarray, yaw_rad: float) -> TrackObstacles:
    return obstacles._replace(
        capsule_start_m=obstacles.capsule_start_m @ rotation.T,
        capsule_end_m=obstacles.capsule_end_m @ rotation.T,
        box_centre_m=obstacles.box_centre_m @ rotation.T,
        box_yaw_rad=np.angle(np.exp(1j * (obstacles.box_yaw_rad + yaw_rad))))


def _attempt(seed: int, attempt: int, d: MixedDistribution,
             collision_radius_m: float) -> MixedVariant:
    rng = np.random.default_rng([seed, attempt])
    start_c, end_c, radii, density = _draw_trunks(rng, d)
    # No draw for the choice where no track turns, so MjQuad-MixedRandom's variants stay as
    # they were before turning tracks existed.
    turning = d.turning_probability > 0 and rng.uniform() < d.turning_probability
    if turning:
        start, waypoints = _draw_turning_points(rng, d)
        tolerance = _uniform(rng, d.turn_tolerance_range_m)
    else:
        start, waypoints = draw_track_points(rng, d)  # the forest rule, on the local patch
        tolerance = d.waypoint_tolerance_m
    track_points = np.vstack([start, waypoints])
    ceiling = None
    if rng.uniform() < d.ceiling_probability:
        ceiling = float(track_points[:, 2].max() + _uniform(rng, d.ceiling_gap_range_m))
    top = d.flight_ceiling_m if ceiling is None else min(d.flight_ceiling_m, ceiling)
    previous = np.vstack([start, waypoints[:-1]])
    directions = waypoints - previous
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    # A wall across a leg that runs across the patch would lie along it, so turning tracks
    # get walls only on the legs that advance along x.
    advance = np.diff(track_points[:, 0])
    wall_legs = np.flatnonzero(advance >= d.min_wall_leg_m) if turning else None
    wall_c, wall_h = _wall_boxes(rng, d, start, waypoints, d.trunk_top_m, wall_legs)
    block_c, block_h = _block_boxes(rng, d)
    box_c, box_h = np.vstack([wall_c, block_c]), np.vstack([wall_h, block_h])
    obstacles = TrackObstacles(start_c, end_c, radii, box_c, box_h, np.zeros(len(box_c)),
                               ceiling)
    obstacles = _clear_points(obstacles, track_points, collision_radius_m + d.waypoint_margin_m)
    # Gates come after the clearing: their bars frame a waypoint closer than that on purpose.
    gate_c, gate_h, gate_yaw, gated = _gate_boxes(rng, d, waypoints, directions)
    # So do hallways' walls (half a hallway's width from its waypoints); no draw where a
    # distribution has none, so the other families' variants stay as they were.
    hall_c, hall_h = np.zeros((0, 3)), np.zeros((0, 3))
    if turning and d.corridor_probability > 0 and rng.uniform() < d.corridor_probability:
        hall_c, hall_h = _corridor_boxes(rng, d, track_points, d.trunk_top_m)
    obstacles = obstacles._replace(
        box_centre_m=np.vstack([obstacles.box_centre_m, gate_c, hall_c]),
        box_half_m=np.vstack([obstacles.box_half_m, gate_h, hall_h]),
        box_yaw_rad=np.concatenate([obstacles.box_yaw_rad, gate_yaw, np.zeros(len(hall_c))]))
    sdf = planning_sdf(obstacles, d, source_hash=f"{SCENE_NAME}-{seed}-{attempt}")
    path = plan_guiding_path(
        sdf, start, waypoints, collision_radius_m + d.planner_margin_m, directions=directions,
        min_clearance_m=collision_radius_m + d.planner_min_margin_m,
        bounds_lo=d.local_lo + [0, 0, 0.5], bounds_hi=np.array([*d.local_hi[:2], top - 0.5]),
        settings=PlannerSettings(resolution_m=d.planner_resolution_m))
    yaw = float(rng.uniform(-np.pi, np.pi))
    rotation = _yaw_matrix(yaw)
    start, waypoints, directions, path = (array @ rotation.T for array in
                                          (start, waypoints, directions, path))
    obstacles = _turned(obstacles, rotation, yaw)
    start_yaw = float(np.arctan2(directions[0, 1], directions[0, 0]))
    track = Track(
        name=f"{SCENE_NAME}_{seed}", file=Path(f"<{SCENE_NAME} seed {seed}>"), scene=SCENE_NAME,
        start_position=start, start_yaw_rad=start_yaw, start_velocity=np.zeros(3),
        waypoint_positions=waypoints, waypoint_directions=directions,
        waypoint_tolerances_m=np.full(len(waypoints), tolerance),
        guiding_path=path, train=True, eval=True,
        description=(f"procedural mixed world, seed {seed}{', turning track' if turning else ''}: "
                     f"{len(obstacles.capsule_radius_m)} "
                     f"trunks (density {density:.3f}/m2), {len(obstacles.box_yaw_rad)} boxes "
                     f"({len(gated)} gates), "
                     f"ceiling {'none' if ceiling is None else f'{ceiling:.2f} m'}, "
                     f"yaw {math.degrees(yaw):.0f} deg"))
    return MixedVariant(int(seed), obstacles, track, yaw, density, gated)


def sample_mixed_variant(seed: int, distribution: MixedDistribution = MixedDistribution(),
                         collision_radius_m: float | None = None) -> MixedVariant:
    """The variant of `seed` (deterministic). collision_radius_m: the drone's (default: the
    shipped platform's), which the clearances of the track build on. Raises PlannerError only
    if every redraw fails."""
    radius = collision_radius_or_shipped(collision_radius_m)
    return first_plannable(SCENE_NAME, seed,
                           lambda attempt: _attempt(int(seed), attempt, distribution, radius))


def cache_dir(distribution: MixedDistribution = MixedDistribution(),
              collision_radius_m: float | None = None) -> Path:
    """Where drawn variants are kept: $MJQUAD_CACHE (default ~/.cache/mjquad)/mixed_random/<hash
    of the distribution, the collision radius and this module's version of the drawing>/."""
    return cache_folder(SCENE_NAME, CACHE_VERSION, collision_radius_or_shipped(collision_radius_m),
                        distribution)


_OBSTACLE_FIELDS = ("capsule_start_m", "capsule_end_m", "capsule_radius_m", "box_centre_m",
                    "box_half_m", "box_yaw_rad")


def _save_variant(path: Path, variant: MixedVariant) -> None:
    """Write atomically (mjquad.fileio), so a killed writer leaves no half file."""
    track, obstacles = variant.track, variant.obstacles
    ceiling = np.nan if obstacles.ceiling_m is None else obstacles.ceiling_m
    with atomic_write(path, "wb") as stream:
        np.savez(stream, **{name: getattr(obstacles, name) for name in _OBSTACLE_FIELDS},
                 ceiling_m=ceiling, yaw_rad=variant.yaw_rad, density_per_m2=variant.density_per_m2,
                 gate_waypoints=np.asarray(variant.gate_waypoints, dtype=np.int64),
                 start=track.start_position, yaw=track.start_yaw_rad,
                 waypoints=track.waypoint_positions, directions=track.waypoint_directions,
                 tolerances=track.waypoint_tolerances_m, path=track.guiding_path,
                 description=track.description)


def _load_variant(path: Path, seed: int) -> MixedVariant:
    """The variant stored at `path`; UnreadableFileError (naming the file) for any damage."""
    stored = read_npz(path, "procedural mixed-world cache file")
    try:
        return _variant_from_arrays(stored, seed)
    except KeyError as error:
        raise UnreadableFileError(f"{path}: field {error} is missing") from None
    except (ValueError, TypeError) as error:
        raise UnreadableFileError(f"{path}: {error}") from None


def _variant_from_arrays(stored: dict, seed: int) -> MixedVariant:
    ceiling = float(stored["ceiling_m"])
    obstacles = TrackObstacles(*(stored[name] for name in _OBSTACLE_FIELDS),
                               ceiling_m=None if math.isnan(ceiling) else ceiling)
    track = cached_track(stored, SCENE_NAME, seed)
    return MixedVariant(seed, obstacles, track, float(stored["yaw_rad"]),
                        float(stored["density_per_m2"]),
                        tuple(int(i) for i in stored["gate_waypoints"]))


def cached_mixed_variant(seed: int, distribution: MixedDistribution = MixedDistribution(),
                         collision_radius_m: float | None = None) -> MixedVariant:
    """sample_mixed_variant through the cache (cache_dir): drawn once per seed and machine. An
    unreadable cache file is drawn again; an unwritable cache folder only costs the caching."""
    radius = collision_radius_or_shipped(collision_radius_m)
    return through_cache(cache_dir(distribution, radius) / f"{int(seed)}.npz",
                         lambda path: _load_variant(path, int(seed)),
                         lambda: sample_mixed_variant(seed, distribution, radius), _save_variant)


def sample_mixed_variants(seeds, distribution: MixedDistribution = MixedDistribution(),
                          processes: int | None = None,
                          collision_radius_m: float | None = None) -> list[MixedVariant]:
    """The variants of several seeds, in order, through the cache (cached_mixed_variant).

    processes: worker processes for the seeds not cached yet (None or 1: this process); see
    mjquad.scene.variant_cache.fill_cache (guard the script's top level with
    `if __name__ == "__main__":`)."""
    seeds = [int(seed) for seed in seeds]
    radius = collision_radius_or_shipped(collision_radius_m)
    fill_cache(cache_dir(distribution, radius), seeds, cached_mixed_variant, distribution, radius,
               processes)
    return [cached_mixed_variant(seed, distribution, radius) for seed in seeds]


def patch_scene(distribution: MixedDistribution = MixedDistribution(),
                name: str = SCENE_NAME) -> SceneDescription:
    """The scene every variant shares: the ground plane and the flight volume (a square that
    holds the patch turned by any yaw), no obstacles (they are per variant, in the task).
    models/scenes/mixed_random.xml is this scene."""
    d = distribution
    return SceneDescription(
        name=name, geoms=(ground_plane(d.world_half_m + 5, d.world_half_m + 5),),
        flight_bounds_lo=tuple(d.bounds_lo), flight_bounds_hi=tuple(d.bounds_hi),
        sdf_resolution_m=0.25,
        comment=("the shared ground of mjquad.scene.random_mixed variants; their obstacles "
                 f"are drawn per variant from {d}"))


# MjQuad-MixedTurns: the mixed worlds where most tracks turn sharply (_draw_turning_points), with
# waypoint tolerances as tight as the office's and the obstacle course's.
TURNING = MixedDistribution(turning_probability=0.7)

# MjQuad-MixedIndoor: the mixed worlds made like the inside of a building, on the office's
# measures (mjquad.scene.office: doors 1.0 x 2.2 m, a ceiling at 3 m, tracks at 1-2 m, waypoint
# tolerance 0.6 m): always a ceiling 1.0-1.5 m above the highest track point, walls across 1-3
# legs with a door-sized opening each (1.0-1.4 m wide, 1.9-2.3 m tall, up to 0.8 m off the
# straight leg), upright columns instead of leaning trunks, sparse (0-0.02 per m2), furniture
# (blocks 0.5-2 m high), fewer gates, and TURNING's sharply turning tracks. Its guiding paths keep
# 0.4 m from the obstacles where they can (the collision radius plus 0.15 m), not 0.6 m: a door
# narrower than 1.2 m leaves no path 0.6 m from both of its sides.
INDOOR = MixedDistribution(
    turning_probability=0.7, wall_probability=1.0, max_walls=3,
    opening_width_range_m=(1.0, 1.4), opening_height_range_m=(1.9, 2.3), opening_jitter_m=0.8,
    ceiling_probability=1.0, ceiling_gap_range_m=(1.0, 1.5), altitude_range_m=(1.0, 2.0),
    density_range_per_m2=(0.0, 0.02), radius_low_range_m=(0.1, 0.2),
    radius_high_range_m=(0.2, 0.35), max_tilt_deg=0.0, gate_probability=0.3,
    block_density_range_per_m2=(0.005, 0.02), block_height_range_m=(0.5, 2.0),
    planner_margin_m=0.15)

# MjQuad-MixedHallways: INDOOR's worlds where the right-angle tracks run along hallways (the
# office's are 2.0 and 2.45 m wide between their walls, its doors 1.0 m) and turn out of them
# through side doors or at junctions, with the wall half a hallway's width past the turn
# (_corridor): the place where the policies trained on INDOOR fail the office's tracks (README,
# Generalization). More of the tracks turn at right angles, and no gates, which the office does
# not have.
HALLWAYS = replace(INDOOR, turning_probability=0.8, square_turn_probability=0.9,
                   corridor_probability=1.0, gate_probability=0.0)
