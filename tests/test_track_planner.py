"""Guiding-path planner and scene validation of tracks, on a small hand-made world.

World: a 10 x 6 x 3 m room (ground at z = 0) split by a wall at x = 5 (0.2 m thick) that has
one square hole, 1 m wide, centred at y = 4.5, z = 1.5.
"""

import time
from pathlib import Path

import numpy as np
import pytest

from mjquad.scene.registry import Scene
from mjquad.sdf.grid import SDFGrid
from mjquad.track import geometry
from mjquad.track.planner import PlannerError, plan_guiding_path, segment_distances
from mjquad.track.schema import TrackError, track_from_dict
from mjquad.track.validate import plan_track_path, validate_track, with_guiding_path

RADIUS_M = 0.25
CLEARANCE_M = 0.4
LO = np.array([0.3, 0.3, 0.3])
HI = np.array([9.7, 5.7, 2.7])


def box_sdf(points, centre, half_size):
    q = np.abs(points - np.asarray(centre)) - np.asarray(half_size)
    return np.linalg.norm(np.maximum(q, 0.0), axis=-1) + np.minimum(q.max(axis=-1), 0.0)


def wall_world(hole_half_width_m=0.5, hole=True) -> SDFGrid:
    spacing = 0.1
    axes = [spacing * np.arange(n) for n in (101, 61, 31)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
    distance = box_sdf(points, [5.0, 3.0, 1.5], [0.1, 3.0, 1.5])
    if hole:
        # Carving: max(wall, -hole) with a hole long in x keeps distances exact near the hole.
        hole_sdf = box_sdf(points, [5.0, 4.5, 1.5], [2.0, hole_half_width_m, hole_half_width_m])
        distance = np.maximum(distance, -hole_sdf)
    distance = np.minimum(distance, points[..., 2])  # ground
    return SDFGrid(distance.astype(np.float32), np.zeros(3), spacing, f"wall-{hole_half_width_m}-{hole}")


@pytest.fixture(scope="module")
def world():
    return wall_world()


def dense_min_distance(sdf, path):
    return segment_distances(sdf, path[:-1], path[1:], 0.01).min()


def test_path_goes_through_the_hole_with_clearance(world):
    began = time.perf_counter()
    path = plan_guiding_path(world, [1.0, 1.0, 1.0], [[9.0, 1.0, 1.5]], CLEARANCE_M,
                             directions=[[1.0, 0.0, 0.0]], min_clearance_m=RADIUS_M,
                             bounds_lo=LO, bounds_hi=HI)
    seconds = time.perf_counter() - began
    assert seconds < 3.0
    np.testing.assert_allclose(path[0], [1.0, 1.0, 1.0])
    assert dense_min_distance(world, path) >= RADIUS_M - 0.01  # the 0.01 m dense step
    # The only way from x < 5 to x > 5 is the hole: where the path crosses x = 5 it is inside it.
    crossing, _ = geometry.waypoint_crossing(path[:-1], path[1:], np.array([5.0, 4.5, 1.5]),
                                             np.array([1.0, 0.0, 0.0]), 0.5)
    assert crossing.sum() == 1
    passed, distance = geometry.waypoint_crossing(path[:-1], path[1:], np.array([9.0, 1.0, 1.5]),
                                                  np.array([1.0, 0.0, 0.0]), 0.01)
    assert passed.sum() == 1 and float(distance[passed][0]) == pytest.approx(0.0, abs=1e-9)
    assert np.all((path >= LO - 1e-9) & (path <= HI + 1e-9))
    # Shortcutting leaves few vertices, and the path is not much longer than the taut string.
    taut = (np.linalg.norm(np.array([4.5, 4.5, 1.5]) - [1.0, 1.0, 1.0])
            + np.linalg.norm(np.array([8.4, 1.0, 1.5]) - [5.5, 4.5, 1.5]) + 1.2)
    length = float(geometry.path_length(geometry.path_arrays(path)))
    assert len(path) <= 10
    assert length < 1.15 * taut


def test_free_straight_leg_needs_no_search(world):
    path = plan_guiding_path(world, [1.0, 1.0, 1.5], [[3.0, 2.0, 1.5]], CLEARANCE_M,
                             directions=[[1.0, 0.0, 0.0]], bounds_lo=LO, bounds_hi=HI)
    np.testing.assert_allclose(path, [[1.0, 1.0, 1.5], [2.4, 2.0, 1.5], [3.0, 2.0, 1.5],
                                      [3.6, 2.0, 1.5]])
    centres = plan_guiding_path(world, [1.0, 1.0, 1.5], [[3.0, 2.0, 1.5], [3.0, 4.0, 1.5]],
                                CLEARANCE_M, bounds_lo=LO, bounds_hi=HI)
    np.testing.assert_allclose(centres, [[1.0, 1.0, 1.5], [3.0, 2.0, 1.5], [3.0, 4.0, 1.5]])


def test_closed_wall_is_unreachable():
    closed = wall_world(hole=False)
    with pytest.raises(PlannerError) as error:
        plan_guiding_path(closed, [1.0, 1.0, 1.0], [[2.0, 3.0, 1.5], [9.0, 1.0, 1.5]], CLEARANCE_M,
                          directions=[[0, 1, 0], [1, 0, 0]], bounds_lo=LO, bounds_hi=HI)
    assert error.value.leg_index == 1


def test_waypoint_in_a_gap_narrower_than_the_planning_clearance():
    # A 0.6 m hole: its centre is 0.3 m from the edges, below the 0.4 m planning clearance but
    # above the collision radius, so only the hard clearance holds there.
    narrow = wall_world(hole_half_width_m=0.3)
    path = plan_guiding_path(narrow, [1.0, 1.0, 1.0], [[5.0, 4.5, 1.5], [9.0, 1.0, 1.5]],
                             CLEARANCE_M, directions=[[1, 0, 0], [1, 0, 0]],
                             min_clearance_m=RADIUS_M, bounds_lo=LO, bounds_hi=HI)
    assert dense_min_distance(narrow, path) >= RADIUS_M - 0.01
    with pytest.raises(PlannerError):  # without the hard clearance the gap is closed
        plan_guiding_path(narrow, [1.0, 1.0, 1.0], [[9.0, 1.0, 1.5]], CLEARANCE_M,
                          bounds_lo=LO, bounds_hi=HI)


# ---------------------------------------------------------------- validation against a scene


@pytest.fixture(scope="module")
def scene(world):
    return Scene(name="wall", xml_path=Path("wall.xml"), sdf=world, flight_bounds_lo=LO,
                 flight_bounds_hi=HI)


def make_track(**changes):
    raw = {
        "scene": "wall",
        "start": {"position": [1.0, 1.0, 1.0]},
        "waypoints": [{"position": [3.0, 2.0, 1.5], "direction": [1, 0, 0], "tolerance": 0.5},
                      {"position": [9.0, 1.0, 1.5], "direction": [1, 0, 0], "tolerance": 0.5}],
    }
    raw.update(changes)
    return track_from_dict(raw, "tracks/wall_test.yaml")


def planned(track, scene):
    return with_guiding_path(track, plan_track_path(track, scene, RADIUS_M))


def test_planned_track_validates(scene):
    track = planned(make_track(), scene)
    validate_track(track, scene, RADIUS_M)
    assert track.guiding_path.shape[1] == 3 and len(track.guiding_path) >= 5


def expect_error(track, scene, field, words):
    with pytest.raises(TrackError) as error:
        validate_track(track, scene, RADIUS_M)
    message = str(error.value)
    assert error.value.field == field
    assert "wall_test.yaml" in message and field in message
    for word in words:
        assert word in message


def test_start_in_collision(scene):
    track = make_track(start={"position": [5.0, 1.0, 1.0]})
    expect_error(track, scene, "start.position", ["inside an obstacle"])


def test_waypoint_inside_or_too_close(scene):
    inside = make_track(waypoints=[{"position": [5.05, 2.0, 1.5], "direction": [1, 0, 0], "tolerance": 0.5}])
    expect_error(inside, scene, "waypoints[0].position", ["inside an obstacle"])
    close = make_track(waypoints=[{"position": [3.0, 2.0, 1.5], "direction": [1, 0, 0], "tolerance": 0.5},
                                  {"position": [5.3, 2.0, 1.5], "direction": [1, 0, 0], "tolerance": 0.5}])
    expect_error(close, scene, "waypoints[1].position", ["collision radius", "0.2"])
    outside = make_track(waypoints=[{"position": [3.0, 2.0, 2.9], "direction": [1, 0, 0], "tolerance": 0.5}])
    expect_error(outside, scene, "waypoints[0].position", ["flight volume"])


def test_guiding_path_through_an_obstacle(scene):
    track = make_track(guiding_path=[[1.0, 1.0, 1.0], [3.0, 2.0, 1.5], [9.0, 1.0, 1.5], [9.5, 1.0, 1.5]])
    expect_error(track, scene, "guiding_path[1]", ["through an obstacle"])


def test_guiding_path_that_misses_a_waypoint_or_the_start(scene):
    good = planned(make_track(), scene)
    # Shift the part before the wall sideways: it passes waypoint 0 0.6 m off, tolerance 0.5 m.
    shifted = good.guiding_path + np.where(good.guiding_path[:, :1] < 4.0, [0.0, 0.6, 0.0], 0.0)
    expect_error(with_guiding_path(good, shifted), scene, "guiding_path", ["does not pass waypoint 0"])
    detour = np.concatenate([[[1.0, 3.0, 1.0]], good.guiding_path[1:]])
    far_start = make_track(start={"position": [1.0, 0.5, 1.0]})
    far_start = with_guiding_path(far_start, np.concatenate([[[3.0, 0.5, 1.0]], detour]))
    expect_error(far_start, scene, "guiding_path", ["from the start position"])


def test_unreachable_waypoint_is_named():
    closed = wall_world(hole=False)
    closed_scene = Scene(name="closed", xml_path=Path("closed.xml"), sdf=closed,
                         flight_bounds_lo=LO, flight_bounds_hi=HI)
    with pytest.raises(TrackError) as error:
        plan_track_path(make_track(), closed_scene, RADIUS_M)
    assert error.value.field == "waypoints[1]"
    assert "unreachable" in str(error.value)


def test_the_track_clearance_is_kept_by_planner_and_validation(scene, world):
    # The hole's centre is 0.5 m from its edges: room for r + 0.2 m, not for r + 0.3 m.
    roomy = planned(make_track(clearance_m=0.2), scene)
    assert dense_min_distance(world, roomy.guiding_path) >= RADIUS_M + 0.2 - 0.01
    validate_track(roomy, scene, RADIUS_M)
    with pytest.raises(TrackError, match=r"field 'waypoints\[1\]' .*unreachable"):
        plan_track_path(make_track(clearance_m=0.3), scene, RADIUS_M)
    # 0.35 m from the wall's face: enough for the collision radius alone, not with the margin.
    near = [{"position": [4.55, 2.0, 1.5], "direction": [1, 0, 0], "tolerance": 0.5}]
    validate_track(make_track(waypoints=near), scene, RADIUS_M)
    with pytest.raises(TrackError) as error:
        validate_track(make_track(waypoints=near, clearance_m=0.2), scene, RADIUS_M)
    assert str(error.value) == (
        "tracks/wall_test.yaml: field 'waypoints[0].position' = [4.55, 2.  , 1.5 ]: closer "
        "to an obstacle (0.350 m) than the collision radius 0.25 m + the track's clearance_m "
        "0.2 m = 0.45 m")
