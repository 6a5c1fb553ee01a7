"""One source per physical parameter: the Platform a world is built for is the one its tracks
are validated for.

What is tested and why:
- load_task_world validates its tracks with the collision radius of the platform it is given
  (it once checked every track for the shipped 0.25 m drone): obstacle_course_0's first
  waypoint sits 0.295 m from an obstacle, so a 0.4 m drone is refused, naming the field and the
  radius, while the shipped drone flies it.
"""

import dataclasses

import pytest

from mjquad.quad.params import load_platform
from mjquad.track.schema import TrackError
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
