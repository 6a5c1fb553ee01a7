"""MjQuad-MixedIndoor: MixedTurns' tracks inside buildings on the office's measures: a ceiling
always, walls with door-sized openings, upright columns, guiding paths that pass the doors."""

import numpy as np
import pytest

from mjquad.envs import get_spec
from mjquad.quad.params import load_platform
from mjquad.scene.random_mixed import INDOOR, sample_mixed_variants
from mjquad.task.config import default_task_config
from mjquad.task.mixed_obstacles import obstacle_set, obstacles_sdf
from mjquad.track.clearances import PROCEDURAL_PLANNING_MARGIN_M
from mjquad.world.mixed_random import HELD_OUT_FIRST_SEED

SEEDS = range(12)


@pytest.fixture(scope="module")
def bank():
    return sample_mixed_variants(SEEDS, INDOOR)


def _local(variant, points):
    """World points (n, 3) turned back into the variant's local frame (+x: travel)."""
    c, s = np.cos(variant.yaw_rad), np.sin(variant.yaw_rad)
    turn_back = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(points) @ turn_back.T


def _doors(variant):
    """(width, height) of each wall's opening, from the wall's boxes in the local frame: the two
    boxes beside the hole span the same heights, neither from the floor nor to the wall's top."""
    obstacles = variant.obstacles
    walls_and_blocks = len(obstacles.box_half_m) - 4 * len(variant.gate_waypoints)  # gates last
    centres = _local(variant, obstacles.box_centre_m)[:walls_and_blocks]
    halves = obstacles.box_half_m[:walls_and_blocks]
    top = INDOOR.trunk_top_m
    walls = {}
    for centre, half in zip(centres, halves):
        low, high = centre[2] - half[2], centre[2] + half[2]
        thin = INDOOR.wall_thickness_range_m[0] / 2 - 1e-9 <= half[0] <= \
            INDOOR.wall_thickness_range_m[1] / 2 + 1e-9
        if thin and low > 1e-6 and high < top - 1e-6:  # a side box of a wall
            walls.setdefault(round(float(centre[0]), 6), []).append((centre[1] - half[1],
                                                                     centre[1] + half[1], low,
                                                                     high))
    doors = []
    for sides in walls.values():
        sides.sort()
        if len(sides) == 2:  # an opening clipped at the patch's side has one side box
            (_, y0, z0, z1), (y1, _, _, _) = sides
            doors.append((y1 - y0, z1 - z0))
    return doors


def test_indoor_variants_have_a_ceiling_doors_and_upright_columns(bank):
    radius = load_platform().collision_radius_m
    doors = []
    for variant in bank:
        track = variant.track
        points = np.vstack([track.start_position, track.waypoint_positions])
        ceiling = variant.obstacles.ceiling_m
        assert ceiling is not None
        assert INDOOR.ceiling_gap_range_m[0] <= ceiling - points[:, 2].max() <= \
            INDOOR.ceiling_gap_range_m[1] + 1e-9
        assert np.all((points[:, 2] >= 1.0 - 1e-9) & (points[:, 2] <= 2.0 + 1e-9))
        capsules = variant.obstacles
        np.testing.assert_allclose(capsules.capsule_start_m[:, :2], capsules.capsule_end_m[:, :2],
                                   atol=1e-9)  # upright
        assert np.all(capsules.capsule_radius_m <= INDOOR.radius_high_range_m[1] + 1e-9)
        doors += _doors(variant)
        # The guiding path keeps the planner's least clearance, the waypoints their margin.
        sdf_set = obstacle_set([variant.obstacles])
        path = track.guiding_path
        dense = np.concatenate([np.linspace(a, b, 20, endpoint=False)
                                for a, b in zip(path[:-1], path[1:])] + [path[-1:]])
        along = obstacles_sdf(sdf_set, np.zeros(1, int), dense[None])[0]
        assert along.min() >= radius + INDOOR.planner_min_margin_m - 0.02  # 5 cm path samples
        at_points = obstacles_sdf(sdf_set, np.zeros(1, int), points[None])[0]
        gated = np.zeros(len(points), bool)
        gated[1 + np.asarray(variant.gate_waypoints, int)] = True
        assert at_points[~gated].min() >= radius + INDOOR.waypoint_margin_m - 1e-9
    widths, heights = np.array(doors).T
    assert len(doors) >= len(bank)  # every variant has a wall; most have a door of two sides
    assert widths.min() >= INDOOR.opening_width_range_m[0] - 1e-9
    assert widths.max() <= INDOOR.opening_width_range_m[1] + 1e-9
    assert heights.max() <= INDOOR.opening_height_range_m[1] + 1e-9
    # Narrower than the 1.2 m that a path at the procedural families' 0.6 m from both sides would
    # need: why its paths keep 0.4 m (INDOOR.planner_margin_m).
    assert widths.min() < 2 * (radius + PROCEDURAL_PLANNING_MARGIN_M)


def test_mixed_indoor_ids_and_generalize_family():
    from mjquad.evaluation.generalize import evaluate_unseen_forests
    from mjquad.evaluation.pilots import load_pilot

    world = get_spec("MjQuad-MixedIndoor-v1").world(num_variants=2, first_seed=5)
    assert world.track_names == ("mixed_random_5", "mixed_random_6")
    assert world.context.trunks.capsule_radius_m.shape == (2, INDOOR.max_capsules)
    evaluation = evaluate_unseen_forests(load_pilot("polynomial"), num_forests=2,
                                         family="MixedIndoor",
                                         config=default_task_config(time_limit_s=3.0))
    assert evaluation.summary.track == f"mixed_indoor[{HELD_OUT_FIRST_SEED}:{HELD_OUT_FIRST_SEED + 2}]"
