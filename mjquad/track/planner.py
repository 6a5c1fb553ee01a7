"""Guiding-path planner: a collision-free polyline from the start through ordered waypoints.

The thesis drew its guiding paths by hand (§4.1.2) and named graph search on the environment as
the way to find them; this module does that on the scene's signed distance field:

1. The flight volume is covered with a planning grid (`resolution_m`, coarser than the SDF when
   that is cheaper) whose cells are free where SDF(cell centre) >= `clearance_m`.
2. Each waypoint gets an approach point `wp - approach_m * direction` and an exit point
   `wp + approach_m * direction`, so the path crosses the waypoint plane in its passing direction
   through the waypoint centre. This straight passage keeps `min_clearance_m` only, as the
   waypoint may sit in a gap narrower than the planning clearance allows.
3. Each leg (start or previous exit -> next approach) is a straight segment when that is free,
   else a 26-connected A* search on the grid. Edge costs are lengths scaled up near obstacles
   (below `preferred_clearance_m`), which keeps the search in the middle of hallways and gaps.
4. The cell chain of each leg is shortcut greedily: from each kept vertex, the furthest later
   vertex in line of sight becomes the next one.

Line-of-sight rule: a segment a -> b is free when every sample along it (every `los_step_m`) has
SDF >= max(min_clearance_m, min(clearance_m, SDF(a), SDF(b))): it keeps the planning clearance
except where its own end points sit closer to an obstacle (a waypoint inside a narrow gap), and
never less than `min_clearance_m`. The returned path is checked with that rule once more.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np


class PlannerError(ValueError):
    """No collision-free guiding path exists (or one of its given points is not free)."""

    def __init__(self, message: str, leg_index: int | None = None):
        super().__init__(message)
        self.leg_index = leg_index  # 0: start -> waypoint 0, k: waypoint k-1 -> waypoint k


@dataclass(frozen=True)
class PlannerSettings:
    """Parameters of `plan_guiding_path` besides the clearance."""

    resolution_m: float = 0.2  # planning grid cell size
    approach_m: float = 0.6  # distance of the approach / exit points from each waypoint
    min_approach_m: float = 0.1  # shortest approach tried when obstacles are near a waypoint
    preferred_clearance_m: float | None = None  # cost rises below it; None: 2 * clearance_m
    proximity_cost: float = 2.0  # edge cost factor at zero margin is 1 + proximity_cost
    los_step_m: float = 0.05  # line-of-sight sample spacing
    max_expansions: int = 2_000_000  # A* gives up after this many cell expansions


def segment_distances(sdf, starts, ends, step_m: float) -> np.ndarray:
    """SDF (m) sampled along segments starts[i] -> ends[i] (N, 3), ends included.

    Every segment gets the same number of samples, spaced at most step_m on the longest one.
    Returns (N, M).
    """
    starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
    ends = np.atleast_2d(np.asarray(ends, dtype=np.float64))
    length = np.linalg.norm(ends - starts, axis=-1)  # (N,)
    num_samples = max(2, int(math.ceil(float(length.max(initial=0.0)) / step_m)) + 1)
    u = np.linspace(0.0, 1.0, num_samples)  # (M,)
    samples = starts[:, None, :] + u[None, :, None] * (ends - starts)[:, None, :]  # (N, M, 3)
    return np.asarray(sdf.query(samples, np), dtype=np.float64)


def _segments_free(sdf, starts, ends, clearance_m, min_clearance_m, los_step_m):
    """Line-of-sight rule of the module docstring for segments starts[i] -> ends[i] (N, 3).

    Returns bool (N,).
    """
    distance = segment_distances(sdf, starts, ends, los_step_m)  # (N, M)
    ends_distance = np.minimum(distance[:, 0], distance[:, -1])
    required = np.maximum(min_clearance_m, np.minimum(clearance_m, ends_distance))  # (N,)
    return np.all(distance >= required[:, None], axis=-1)


class _PlanningGrid:
    """Cells of the flight volume, their free flags and A* on them."""

    def __init__(self, sdf, lo, hi, settings: PlannerSettings, clearance_m: float):
        self.resolution_m = settings.resolution_m
        self.lo = np.asarray(lo, dtype=np.float64)
        cells_per_axis = np.floor((np.asarray(hi) - self.lo) / self.resolution_m) + 1
        self.shape = tuple(int(n) for n in np.maximum(cells_per_axis, 1))
        axes = [self.lo[d] + self.resolution_m * np.arange(self.shape[d]) for d in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)  # (nx, ny, nz, 3)
        self.distance = sdf.query(centres, np).astype(np.float64)  # (nx, ny, nz)
        preferred = settings.preferred_clearance_m or 2.0 * clearance_m
        shortfall = np.clip((preferred - self.distance) / preferred, 0.0, 1.0)
        self.cost_factor = 1.0 + settings.proximity_cost * shortfall  # (nx, ny, nz)
        self.free = self.distance >= clearance_m
        self.max_expansions = settings.max_expansions
        # A padded copy with a blocked border, flattened, lets A* skip bounds checks.
        padded_shape = tuple(n + 2 for n in self.shape)
        self._strides = (padded_shape[1] * padded_shape[2], padded_shape[2], 1)
        free_padded = np.zeros(padded_shape, dtype=bool)
        free_padded[1:-1, 1:-1, 1:-1] = self.free
        cost_padded = np.ones(padded_shape)
        cost_padded[1:-1, 1:-1, 1:-1] = self.cost_factor
        self._free_flat = free_padded.ravel().tolist()
        self._cost_flat = cost_padded.ravel().tolist()
        self._padded_size = free_padded.size
        self._neighbours = []  # (flat offset, step length m)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    if dx or dy or dz:
                        offset = dx * self._strides[0] + dy * self._strides[1] + dz
                        step_m = self.resolution_m * math.sqrt(dx * dx + dy * dy + dz * dz)
                        self._neighbours.append((offset, step_m))

    def centre(self, index) -> np.ndarray:
        return self.lo + self.resolution_m * np.asarray(index, dtype=np.float64)

    def _flat(self, index) -> int:
        return sum((int(i) + 1) * s for i, s in zip(index, self._strides))

    def _unflat(self, flat: int) -> tuple[int, int, int]:
        i, rest = divmod(flat, self._strides[0])
        j, k = divmod(rest, self._strides[1])
        return i - 1, j - 1, k - 1

    def entry_cells(self, point, sdf, clearance_m, min_clearance_m, los_step_m, radius_cells=3):
        """Free cells near `point` that it sees, nearest first, as index tuples."""
        base = np.round((np.asarray(point) - self.lo) / self.resolution_m).astype(int)
        span = np.arange(-radius_cells, radius_cells + 1)
        offsets = np.stack(np.meshgrid(span, span, span, indexing="ij"), axis=-1).reshape(-1, 3)
        cells = base + offsets
        inside = np.all((cells >= 0) & (cells < np.asarray(self.shape)), axis=-1)
        cells = cells[inside]
        cells = cells[self.free[cells[:, 0], cells[:, 1], cells[:, 2]]]
        if len(cells) == 0:
            return []
        centres = self.centre(cells)
        order = np.argsort(np.linalg.norm(centres - point, axis=-1), kind="stable")
        cells, centres = cells[order], centres[order]
        visible = _segments_free(sdf, np.broadcast_to(point, centres.shape), centres, clearance_m,
                                 min_clearance_m, los_step_m)
        return [tuple(c) for c in cells[visible]]

    def astar(self, start_cells, goal_cells, goal_point):
        """Cell chain (list of index tuples) from any start cell to any goal cell, or None."""
        res = self.resolution_m
        goal_flat = {self._flat(c) for c in goal_cells}
        gx, gy, gz = ((np.asarray(goal_point) - self.lo) / res).tolist()
        sqrt2_1, sqrt3_2 = math.sqrt(2) - 1.0, math.sqrt(3) - math.sqrt(2)

        def heuristic(flat):
            # Octile distance in 3-D to the goal point: exact for 26-connected moves in free space.
            i, j, k = self._unflat(flat)
            d = sorted((abs(i - gx), abs(j - gy), abs(k - gz)))
            return res * (d[2] + sqrt2_1 * d[1] + sqrt3_2 * d[0])

        g_score = {}
        parent = {}
        heap = []
        for cell in start_cells:
            flat = self._flat(cell)
            g_score[flat] = 0.0
            parent[flat] = -1
            heapq.heappush(heap, (heuristic(flat), flat))
        free, cost, neighbours = self._free_flat, self._cost_flat, self._neighbours
        closed = bytearray(self._padded_size)
        expansions = 0
        while heap:
            _, flat = heapq.heappop(heap)
            if closed[flat]:
                continue
            if flat in goal_flat:
                chain = []
                while flat != -1:
                    chain.append(self._unflat(flat))
                    flat = parent[flat]
                return chain[::-1]
            closed[flat] = 1
            expansions += 1
            if expansions > self.max_expansions:
                return None
            g_here = g_score[flat]
            cost_here = cost[flat]
            for offset, step_m in neighbours:
                nb = flat + offset
                if not free[nb] or closed[nb]:
                    continue
                g_new = g_here + step_m * 0.5 * (cost_here + cost[nb])
                if g_new < g_score.get(nb, math.inf):
                    g_score[nb] = g_new
                    parent[nb] = flat
                    heapq.heappush(heap, (g_new + heuristic(nb), nb))
        return None


def _shortcut(sdf, points, clearance_m, min_clearance_m, los_step_m):
    """Greedy line-of-sight shortcutting of the polyline points (N, 3); keeps both ends."""
    kept = [0]
    current = 0
    last = len(points) - 1
    while current < last:
        candidates = np.arange(current + 1, last + 1)
        visible = _segments_free(sdf, np.broadcast_to(points[current], (len(candidates), 3)),
                                 points[candidates], clearance_m, min_clearance_m, los_step_m)
        visible[0] = True  # neighbouring chain vertices stay connected (checked at the end)
        blocked = np.flatnonzero(~visible)
        current = int(candidates[blocked[0] - 1]) if len(blocked) else last
        kept.append(current)
    return points[kept]


def _anchor_points(sdf, waypoint, direction, clearance_m, min_clearance_m, settings, index,
                   bounds_lo, bounds_hi):
    """Approach and exit points of waypoint `index`, shortened until the passage is free and
    inside the flight volume."""
    unit = direction / np.linalg.norm(direction)
    approach_m = settings.approach_m
    while approach_m >= settings.min_approach_m - 1e-9:
        approach = waypoint - approach_m * unit
        exit_point = waypoint + approach_m * unit
        ends = np.stack([approach, exit_point])  # (2, 3)
        ends_clear = (sdf.query(ends, np) >= min_clearance_m) & np.all(
            (ends >= bounds_lo) & (ends <= bounds_hi), axis=-1)
        # The waypoint was placed by hand, maybe inside a narrow gap: its straight passage only
        # has to keep the hard clearance.
        passage = _segments_free(sdf, np.stack([approach, waypoint]),
                                 np.stack([waypoint, exit_point]), min_clearance_m,
                                 min_clearance_m, settings.los_step_m)
        if np.all(ends_clear) and np.all(passage):
            return approach, exit_point
        approach_m *= 0.5
    raise PlannerError(
        f"waypoint {index} at {waypoint.tolist()}: no free straight passage of "
        f"{settings.min_approach_m} m along its direction {direction.tolist()}",
        leg_index=index,
    )


def _dedupe(points, tolerance_m=1e-6):
    """Drop consecutive repeated vertices of points (N, 3)."""
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(points, axis=0), axis=-1) > tolerance_m
    return points[keep]


def plan_guiding_path(
    sdf,
    start,
    waypoints,
    clearance_m: float,
    *,
    directions=None,
    min_clearance_m: float | None = None,
    bounds_lo=None,
    bounds_hi=None,
    settings: PlannerSettings | None = None,
) -> np.ndarray:
    """Collision-free guiding path from `start` through `waypoints` in order. Returns (P, 3) m.

    sdf: an object with `query(points, xp)` (an SDFGrid); start: (3,) m; waypoints: (K, 3) m;
    directions: (K, 3) passing directions (any length); None plans through the centres only.
    clearance_m: clearance kept by the graph search (collision radius + margin).
    min_clearance_m: clearance every returned segment keeps (default clearance_m); set it to the
    collision radius so waypoints inside gaps narrower than 2 * clearance_m stay reachable.
    bounds_lo / bounds_hi: (3,) flight volume searched, within the SDF grid's extent (default).
    Raises PlannerError (with `leg_index`) when a leg has no path.
    """
    settings = settings or PlannerSettings()
    min_clearance_m = clearance_m if min_clearance_m is None else min_clearance_m
    start = np.asarray(start, dtype=np.float64).reshape(3)
    waypoints = np.asarray(waypoints, dtype=np.float64).reshape(-1, 3)
    grid_lo, grid_hi = sdf.bounds
    bounds_lo = np.maximum(grid_lo, grid_lo if bounds_lo is None else np.asarray(bounds_lo, float))
    bounds_hi = np.minimum(grid_hi, grid_hi if bounds_hi is None else np.asarray(bounds_hi, float))
    los_step_m = settings.los_step_m

    # Fixed points the path must visit, grouped per leg: (leg start, leg end, then passage points).
    anchors = []  # list of (approach, waypoint, exit)
    for index, waypoint in enumerate(waypoints):
        if directions is None:
            anchors.append((waypoint, waypoint, waypoint))
            continue
        approach, exit_point = _anchor_points(sdf, waypoint, np.asarray(directions[index], float),
                                              clearance_m, min_clearance_m, settings, index,
                                              bounds_lo, bounds_hi)
        anchors.append((approach, waypoint, exit_point))

    grid = None
    path = [start[None, :]]
    leg_start = start
    for index, (approach, waypoint, exit_point) in enumerate(anchors):
        if _segments_free(sdf, leg_start, approach, clearance_m, min_clearance_m, los_step_m)[0]:
            leg = np.stack([leg_start, approach])
        else:
            if grid is None:
                grid = _PlanningGrid(sdf, bounds_lo, bounds_hi, settings, clearance_m)
            leg = _plan_leg(grid, sdf, leg_start, approach, clearance_m, min_clearance_m,
                            los_step_m, index)
        path.append(leg[1:])
        path.append(np.stack([waypoint, exit_point]))
        leg_start = exit_point
    points = _dedupe(np.concatenate(path, axis=0))
    if len(points) < 2:
        raise PlannerError("the guiding path needs at least two distinct points", leg_index=0)
    ok = _segments_free(sdf, points[:-1], points[1:], min_clearance_m, min_clearance_m, los_step_m)
    if not np.all(ok):
        bad = int(np.flatnonzero(~ok)[0])
        raise PlannerError(f"planned segment {bad} ({points[bad].tolist()} -> "
                           f"{points[bad + 1].tolist()}) comes closer than {min_clearance_m} m to "
                           "an obstacle; try a finer resolution_m")
    return points


def _plan_leg(grid, sdf, leg_start, leg_end, clearance_m, min_clearance_m, los_step_m, index):
    """A* plus shortcutting from leg_start to leg_end (3,). Returns (N, 3) including both ends."""
    start_cells = grid.entry_cells(leg_start, sdf, clearance_m, min_clearance_m, los_step_m)
    goal_cells = grid.entry_cells(leg_end, sdf, clearance_m, min_clearance_m, los_step_m)
    what = "the start" if index == 0 else f"waypoint {index - 1}"
    if not start_cells:
        raise PlannerError(f"leg {index}: no free planning cell is visible from {what} at "
                           f"{leg_start.tolist()}", leg_index=index)
    if not goal_cells:
        raise PlannerError(f"leg {index}: no free planning cell is visible from the approach of "
                           f"waypoint {index} at {leg_end.tolist()}", leg_index=index)
    chain = grid.astar(start_cells, goal_cells, leg_end)
    if chain is None:
        raise PlannerError(f"leg {index}: no collision-free path from {what} to waypoint {index} "
                           f"with clearance {clearance_m} m", leg_index=index)
    points = np.concatenate([leg_start[None], grid.centre(chain), leg_end[None]], axis=0)
    return _shortcut(sdf, points, clearance_m, min_clearance_m, los_step_m)
