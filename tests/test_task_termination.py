"""End-of-episode flags: each crash cause, success, the time limit, and their separation."""

import numpy as np

from mjquad.task.termination import state_is_finite, termination_flags

LO, HI = np.array([-1.0, -5.0, 0.0]), np.array([20.0, 5.0, 6.0])


def flags(position=(1.0, 0.0, 1.0), sdf=2.0, distance=0.5, next_waypoint=1, step_count=10,
          finite=True):
    return termination_flags(
        position_m=np.array([position]),
        sdf_at_position_m=np.array([sdf]),
        collision_radius_m=0.25,
        distance_to_path_m=np.array([distance]),
        d_gp_max_m=2.0,
        bounds_lo_m=LO,
        bounds_hi_m=HI,
        finite=np.array([finite]),
        next_waypoint=np.array([next_waypoint]),
        waypoint_count=np.array([3]),
        step_count=np.array([step_count]),
        max_episode_steps=2000,
    )


def only(result, *names):
    """Flags that are set, by name."""
    return {name for name, value in result._asdict().items() if value[0]} == set(names)


def test_flying_freely_ends_nothing():
    assert only(flags())


def test_collision_at_the_collision_radius():
    assert only(flags(sdf=0.249), "collision", "crashed", "terminated")
    assert only(flags(sdf=0.25))  # touching the sphere's surface is not yet a collision


def test_too_far_from_the_guiding_path():
    assert only(flags(distance=2.01), "too_far", "crashed", "terminated")
    assert only(flags(distance=2.0))


def test_out_of_scene_bounds_per_axis():
    for position in [(-1.1, 0, 1), (21, 0, 1), (1, -5.5, 1), (1, 5.5, 1), (1, 0, -0.1), (1, 0, 7)]:
        assert only(flags(position=position), "out_of_bounds", "crashed", "terminated")


def test_non_finite_state_terminates_only_as_non_finite():
    position = np.array([[np.nan, 0.0, 1.0]])
    finite = state_is_finite([position, np.zeros((1, 4))])
    assert not finite[0]
    result = flags(position=(np.nan, 0.0, 1.0), sdf=np.nan, distance=np.nan, finite=False)
    assert only(result, "non_finite", "crashed", "terminated")


def test_success_after_the_last_waypoint():
    assert only(flags(next_waypoint=3), "success", "terminated")
    # Crashing while passing the last waypoint is a crash, not a success.
    assert only(flags(next_waypoint=3, sdf=0.1), "collision", "crashed", "terminated")


def test_time_limit_truncates_and_never_terminates():
    assert only(flags(step_count=2000), "truncated")
    assert only(flags(step_count=1999))
    # Terminated and truncated stay exclusive.
    assert only(flags(step_count=2000, sdf=0.0), "collision", "crashed", "terminated")
