"""One source per physical parameter: the Platform a world is built for is the one its tracks
are validated for, and the procedural clearances derive from its collision radius.

What is tested and why:
- load_task_world validates its tracks with the collision radius of the platform it is given
  (it once checked every track for the shipped 0.25 m drone): obstacle_course_0's first
  waypoint sits 0.295 m from an obstacle, so a 0.4 m drone is refused, naming the field and the
  radius, while the shipped drone flies it;
- the clearances of the procedural generators are the collision radius plus a named margin
  (mjquad.track.clearances): for the shipped radius the old constants exactly (the cached
  variants and shipped paths are drawn with the same numbers), and a world built for a larger
  drone draws its forests for that drone, cached apart.
"""

import dataclasses

import numpy as np
import pytest

from mjquad.quad.params import load_platform
from mjquad.scene import random_forest, random_mixed
from mjquad.track import clearances
from mjquad.track.schema import TrackError
from mjquad.world.forest_random import random_forest_world
from mjquad.world.task_world import load_task_world

PLATFORM = load_platform()


def test_a_world_validates_its_tracks_for_its_own_platform():
    large = dataclasses.replace(PLATFORM, collision_radius_m=0.4)
    with pytest.raises(TrackError) as raised:
        load_task_world(["obstacle_course_0"], platform=large)
    message = str(raised.value)
    assert "waypoints[0].position" in message and "obstacle_course_0" in message
    assert "collision radius 0.4 m" in message and "(0.295 m)" in message
    world = load_task_world(["obstacle_course_0"])  # the shipped 0.25 m drone
    assert world.platform == PLATFORM
    assert float(world.context.collision_radius_m) == 0.25
    # A custom platform that fits is the one the world carries and ends episodes on.
    small = dataclasses.replace(PLATFORM, collision_radius_m=0.2)
    world = load_task_world(["obstacle_course_0"], platform=small)
    assert world.platform is small and float(world.context.collision_radius_m) == 0.2


def test_margins_give_the_drawn_clearances_for_the_shipped_radius():
    radius = PLATFORM.collision_radius_m
    assert radius == 0.25
    # The absolute clearances the variants and shipped paths were first drawn with, exactly.
    assert radius + clearances.PROCEDURAL_WAYPOINT_MARGIN_M == 1.0
    assert radius + clearances.PROCEDURAL_PLANNING_MARGIN_M == 0.6
    assert radius + clearances.PROCEDURAL_PATH_MARGIN_M == 0.35
    assert radius + clearances.PLANNING_MARGIN_M == 0.4
    assert radius + clearances.TRAJECTORY_MARGIN_M == 0.3
    for distribution in (random_forest.ForestDistribution(), random_mixed.MixedDistribution()):
        assert distribution.waypoint_margin_m == clearances.PROCEDURAL_WAYPOINT_MARGIN_M
        assert distribution.planner_margin_m == clearances.PROCEDURAL_PLANNING_MARGIN_M
        assert distribution.planner_min_margin_m == clearances.PROCEDURAL_PATH_MARGIN_M
    assert clearances.clearance_m(radius, None, 0.15) == 0.4
    assert clearances.clearance_m(radius, 0.5, 0.15) == 0.75  # a track's own clearance_m wins


def _waypoint_gap_m(variant) -> float:
    track = variant.track
    points = np.vstack([track.start_position, track.waypoint_positions])
    gaps = (np.linalg.norm(variant.trunk_xy_m[:, None] - points[None, :, :2], axis=-1)
            - variant.trunk_radius_m[:, None])
    return float(gaps.min(initial=np.inf))


def test_a_forest_world_draws_its_variants_for_its_platform():
    large = dataclasses.replace(PLATFORM, collision_radius_m=0.5)
    seeds = range(3)
    shipped = random_forest.sample_forest_variants(seeds)
    drawn = random_forest.sample_forest_variants(seeds, collision_radius_m=0.5)
    assert random_forest.cache_dir() != random_forest.cache_dir(collision_radius_m=0.5)
    # The trunks near the track are cleared for the larger drone: 0.5 + 0.75 m from every one.
    assert min(_waypoint_gap_m(v) for v in drawn) >= 0.5 + clearances.PROCEDURAL_WAYPOINT_MARGIN_M
    assert min(_waypoint_gap_m(v) for v in shipped) >= 0.25 + clearances.PROCEDURAL_WAYPOINT_MARGIN_M
    assert any(len(a.trunk_radius_m) < len(b.trunk_radius_m) for a, b in zip(drawn, shipped))
    world = random_forest_world(num_variants=3, platform=large)
    assert world.platform is large
    for index, variant in enumerate(drawn):
        np.testing.assert_array_equal(world.bank.start_position_m[index],
                                      variant.track.start_position)
        count = len(variant.trunk_radius_m)
        assert int(np.sum(world.context.trunks.radius_m[index] > 0)) == count
