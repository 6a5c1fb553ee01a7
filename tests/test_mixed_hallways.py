"""MjQuad-MixedHallways: MixedIndoor's worlds where the right-angle tracks run along hallways and
turn out of them through side doors, with a wall half a hallway's width past the turn (the place
where the policies trained on MixedIndoor fail the office's tracks)."""

from dataclasses import replace

import numpy as np
import pytest

from mjquad.envs import get_spec
from mjquad.quad.params import load_platform
from mjquad.scene.random_mixed import (CORRIDOR_MAX_BOXES, HALLWAYS, INDOOR, _corridor,
                                       sample_mixed_variants)
from mjquad.task.config import default_task_config
from mjquad.task.mixed_obstacles import obstacle_set, obstacles_sdf
from mjquad.world.mixed_random import HELD_OUT_FIRST_SEED

SEEDS = range(12)
TOP_M = 9.0
# One width, thickness and door width, so the walls of a hand-made leg can be computed by hand.
FIXED = replace(HALLWAYS, corridor_width_range_m=(2.0, 2.0), wall_thickness_range_m=(0.2, 0.2),
                corridor_opening_range_m=(1.0, 1.0))
# A right-angle track: north 5 m, east 6 m, south 8 m (start, then three waypoints).
POINTS = np.array([[0.0, 0.0, 1.5], [0.0, 5.0, 1.5], [6.0, 5.0, 1.5], [6.0, -3.0, 1.5]])


def _boxes(centres, halves):
    """Sorted rows (centre x, y, half x, y) of boxes, and their heights (low, high)."""
    centres, halves = np.array(centres), np.array(halves)
    rows = np.round(np.concatenate([centres[:, :2], halves[:, :2]], axis=1), 9)
    return rows[np.lexsort(rows.T[::-1])], centres[:, 2] - halves[:, 2], centres[:, 2] + halves[:, 2]


def test_a_middle_leg_gets_side_doors_at_both_turns_and_walls_across_both_ends():
    """Leg 1 runs east from (0, 5) to (6, 5): 1 m each side to the wall surfaces (0.2 m thick),
    from 1 m behind its start to 1 m past its end. The track comes in from the south at x = 0 and
    leaves to the south at x = 6, so the south wall has a 1 m door centred on each turn point."""
    centres, halves = _corridor(np.random.default_rng(0), FIXED, POINTS, 1, TOP_M)
    rows, low, high = _boxes(centres, halves)
    expected = np.array([
        [-1.1, 5.0, 0.1, 1.2],   # across the back end, its surface 1 m behind (0, 5)
        [-0.85, 3.9, 0.35, 0.1],  # south wall, x -1.2 .. -0.5 (door 1: x -0.5 .. 0.5)
        [3.0, 3.9, 2.5, 0.1],     # south wall, x 0.5 .. 5.5 (door 2: x 5.5 .. 6.5)
        [3.0, 6.1, 4.2, 0.1],     # the north wall, whole: x -1.2 .. 7.2
        [6.85, 3.9, 0.35, 0.1],   # south wall, x 6.5 .. 7.2
        [7.1, 5.0, 0.1, 1.2],     # across the front end, its surface 1 m past the turn at (6, 5)
    ])
    np.testing.assert_allclose(rows, expected, atol=1e-9)
    np.testing.assert_allclose(low, 0.0)
    np.testing.assert_allclose(high, TOP_M)
    assert len(rows) == CORRIDOR_MAX_BOXES


def test_the_first_leg_is_closed_behind_the_start_and_the_last_leg_open_at_its_end():
    first, _ = _corridor(np.random.default_rng(0), FIXED, POINTS, 0, TOP_M)
    rows, _, _ = _boxes(first, _)
    # North from (0, 0): the track leaves to the east at (0, 5): a door in the east wall there.
    np.testing.assert_allclose(rows, np.array([
        [-1.1, 2.5, 0.1, 3.7],    # the west wall, whole: y -1.2 .. 6.2
        [0.0, -1.1, 1.2, 0.1],    # across the back, 1 m behind the start
        [0.0, 6.1, 1.2, 0.1],     # across the front, 1 m past the turn
        [1.1, 1.65, 0.1, 2.85],   # east wall, y -1.2 .. 4.5
        [1.1, 5.85, 0.1, 0.35],   # east wall, y 5.5 .. 6.2
    ]), atol=1e-9)
    last, halves = _corridor(np.random.default_rng(0), FIXED, POINTS, 2, TOP_M)
    rows, _, _ = _boxes(last, halves)
    # South from (6, 5), the track came in from the west: a door in the west wall at y = 5,
    # nothing across the far end (the episode ends at the last waypoint).
    np.testing.assert_allclose(rows, np.array([
        [4.9, 0.15, 0.1, 4.35],   # west wall, y -4.2 (1.2 m past the end) .. 4.5
        [4.9, 5.85, 0.1, 0.35],   # west wall, y 5.5 .. 6.2
        [6.0, 6.1, 1.2, 0.1],     # across the back, 1 m north of (6, 5)
        [7.1, 1.0, 0.1, 5.2],     # the east wall, whole: y -4.2 .. 6.2
    ]), atol=1e-9)


@pytest.fixture(scope="module")
def bank():
    return sample_mixed_variants(SEEDS, HALLWAYS)


def _first_hit_m(variant, point, direction, reach_m=4.0, step_m=0.01):
    """Distance from `point` along the horizontal unit `direction` to the first obstacle
    surface (the analytic SDF's zero), or inf within reach_m."""
    sdf_set = obstacle_set([variant.obstacles])
    steps = np.arange(0.0, reach_m, step_m)
    samples = point[None] + steps[:, None] * direction[None]
    sdf = obstacles_sdf(sdf_set, np.zeros(1, int), samples[None])[0]
    blocked = np.flatnonzero(sdf <= 0.0)
    return steps[blocked[0]] if blocked.size else np.inf


def test_hallway_variants_have_a_wall_past_their_turns_and_paths_that_keep_clear(bank):
    radius = load_platform().collision_radius_m
    width_lo, width_hi = HALLWAYS.corridor_width_range_m
    with_hallways = walls_past_turns = turns = 0
    for variant in bank:
        obstacles = variant.obstacles
        assert len(obstacles.box_half_m) <= HALLWAYS.max_boxes
        low = obstacles.box_centre_m[:, 2] - obstacles.box_half_m[:, 2]
        high = obstacles.box_centre_m[:, 2] + obstacles.box_half_m[:, 2]
        # Hallway walls run from the floor to the walls' top (INDOOR's walls have a door in
        # them, its blocks stop at 2 m).
        with_hallways += bool(np.any((np.abs(low) < 1e-9) & (np.abs(high - TOP_M) < 1e-9)))
        track = variant.track
        points = np.vstack([track.start_position, track.waypoint_positions])
        for k in range(1, len(points) - 1):  # the turns: every waypoint but the last
            incoming = points[k] - points[k - 1]
            incoming[2] = 0.0
            incoming /= np.linalg.norm(incoming)
            hit = _first_hit_m(variant, points[k], incoming)
            turns += 1
            if width_lo / 2 - 0.02 <= hit <= width_hi / 2 + 0.02:
                walls_past_turns += 1
        # The guiding path keeps the planner's least clearance.
        sdf_set = obstacle_set([obstacles])
        path = track.guiding_path
        dense = np.concatenate([np.linspace(a, b, 20, endpoint=False)
                                for a, b in zip(path[:-1], path[1:])] + [path[-1:]])
        along = obstacles_sdf(sdf_set, np.zeros(1, int), dense[None])[0]
        assert along.min() >= radius + HALLWAYS.planner_min_margin_m - 0.02  # 5 cm path samples
        assert obstacles.ceiling_m is not None
    # 80 % of the tracks turn, 90 % of those at right angles, every one of those with
    # hallways: 72 % expected, 10 of seeds 0-11 measured.
    assert with_hallways >= 8
    # A drone that flies on straight at a turn meets a wall half a hallway's width past it:
    # measured at 29 of the 51 turns of seeds 0-11 (at the others no hallway ends or starts,
    # and the nearest obstacle ahead stands elsewhere or not within 4 m).
    assert walls_past_turns >= turns / 3


def test_indoor_variants_have_no_hallways_and_hallway_variants_no_gates():
    assert INDOOR.corridor_probability == 0.0
    # The padded box count: INDOOR's 3 walls of 4 boxes, 2 gates of 4 and 9 blocks (29); HALLWAYS
    # drops the gates it never draws and adds 3 hallways of 6.
    assert INDOOR.max_boxes == 12 + 8 + 9
    assert HALLWAYS.max_boxes == 12 + 9 + CORRIDOR_MAX_BOXES * HALLWAYS.max_corridors


def test_mixed_hallways_ids_and_generalize_family():
    from mjquad.evaluation.generalize import evaluate_unseen_forests
    from mjquad.evaluation.pilots import load_pilot

    world = get_spec("MjQuad-MixedHallways-v1").world(num_variants=2, first_seed=5)
    assert world.track_names == ("mixed_random_5", "mixed_random_6")
    assert world.context.trunks.box_half_m.shape[1] == HALLWAYS.max_boxes
    evaluation = evaluate_unseen_forests(load_pilot("polynomial"), num_forests=2,
                                         family="MixedHallways",
                                         config=default_task_config(time_limit_s=3.0))
    assert evaluation.summary.track == \
        f"mixed_hallways[{HELD_OUT_FIRST_SEED}:{HELD_OUT_FIRST_SEED + 2}]"
