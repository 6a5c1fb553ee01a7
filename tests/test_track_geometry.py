"""Guiding-path and waypoint geometry: analytic cases, properties, NumPy vs JAX parity."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjquad.track import geometry


coordinate = st.floats(-5.0, 5.0, allow_nan=False, allow_infinity=False)


@st.composite
def monotone_paths(draw, min_points=2, max_points=7):
    """Polylines whose x strictly increases (>= 0.2 m per vertex), so they never self-intersect."""
    count = draw(st.integers(min_points, max_points))
    steps = draw(st.lists(st.floats(0.2, 2.0), min_size=count - 1, max_size=count - 1))
    x = np.concatenate([[0.0], np.cumsum(steps)])
    yz = np.asarray(draw(st.lists(st.tuples(coordinate, coordinate), min_size=count, max_size=count)))
    return np.column_stack([x, yz])


points3 = st.tuples(coordinate, coordinate, coordinate).map(np.asarray)


def box_sdf(points, centre, half_size, xp=np):
    """Exact SDF of an axis-aligned box (m)."""
    q = xp.abs(points - xp.asarray(centre)) - xp.asarray(half_size)
    outside = xp.linalg.norm(xp.maximum(q, 0.0), axis=-1)
    return outside + xp.minimum(xp.max(q, axis=-1), 0.0)


# ---------------------------------------------------------------- closest point, analytic


def test_closest_point_on_l_shaped_path():
    path = geometry.path_arrays(np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [2, 2, 2]], float))
    queries = np.array([[0.5, -1.0, 0.0], [3.0, 1.0, 0.0], [2.0, 2.0, 5.0], [-1.0, 0.0, 0.0]])
    point, arclength, distance = geometry.closest_point_on_path(path, queries)
    np.testing.assert_allclose(point, [[0.5, 0, 0], [2, 1, 0], [2, 2, 2], [0, 0, 0]])
    np.testing.assert_allclose(arclength, [0.5, 3.0, 6.0, 0.0])
    np.testing.assert_allclose(distance, [1.0, 1.0, 3.0, 1.0])
    assert float(geometry.path_length(path)) == pytest.approx(6.0)


def test_equidistant_query_goes_to_the_earlier_segment():
    path = geometry.path_arrays(np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0]], float))
    _, arclength, distance = geometry.closest_point_on_path(path, np.array([1.0, 1.0, 0.0]))
    assert float(arclength) == pytest.approx(1.0)
    assert float(distance) == pytest.approx(1.0)


def test_point_at_arclength_clips_to_the_ends():
    path = geometry.path_arrays(np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0]], float))
    points = geometry.point_at_arclength(path, np.array([-1.0, 0.0, 1.0, 2.5, 4.0, 9.0]))
    np.testing.assert_allclose(points, [[0, 0, 0], [0, 0, 0], [1, 0, 0], [2, 0.5, 0], [2, 2, 0],
                                        [2, 2, 0]])


def test_padded_path_gives_the_same_answers():
    raw = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 1]], float)
    path = geometry.path_arrays(raw)
    padded = geometry.path_arrays(geometry.pad_path(raw, 6))
    queries = np.array([[1.0, 3.0, 0.0], [5.0, 5.0, 5.0], [0.0, -1.0, 0.0]])
    for a, b in zip(geometry.closest_point_on_path(path, queries),
                    geometry.closest_point_on_path(padded, queries)):
        np.testing.assert_allclose(a, b)
    s = np.array([0.0, 1.7, 3.0, 10.0])
    np.testing.assert_allclose(geometry.point_at_arclength(path, s),
                               geometry.point_at_arclength(padded, s))


def test_batched_paths_match_one_path_at_a_time():
    rng = np.random.default_rng(0)
    raw = np.cumsum(rng.normal(size=(4, 6, 3)), axis=1)  # 4 paths of 6 points
    queries = rng.normal(size=(4, 3)) * 2.0
    batched = geometry.closest_point_on_path(geometry.path_arrays(raw), queries)
    s = rng.uniform(0.0, 5.0, size=4)
    batched_points = geometry.point_at_arclength(geometry.path_arrays(raw), s)
    for i in range(4):
        single = geometry.closest_point_on_path(geometry.path_arrays(raw[i]), queries[i])
        for a, b in zip(batched, single):
            np.testing.assert_allclose(a[i], b)
        np.testing.assert_allclose(batched_points[i],
                                   geometry.point_at_arclength(geometry.path_arrays(raw[i]), s[i]))


# A hairpin: 20 m along +x at y = 0, 1 m across, 20 m back at y = 1 (arclength 0-41 m).
HAIRPIN = np.array([[0, 0, 0], [20, 0, 0], [20, 1, 0], [0, 1, 0]], float)


def test_windowed_search_keeps_to_the_part_of_the_path_it_is_on():
    path = geometry.path_arrays(HAIRPIN)
    query = np.array([5.0, 0.6, 0.0])
    # The whole path: the return leg is nearer (0.4 m, arclength 21 + 15 = 36 m).
    _, s, d = geometry.closest_point_on_path(path, query)
    assert (s, d) == pytest.approx((36.0, 0.4))
    # Between arclengths 0 and 9 m: the outbound leg, 0.6 m away at 5 m.
    point, s, d = geometry.closest_point_on_path(path, query, np, (0.0, 9.0))
    assert (s, d) == pytest.approx((5.0, 0.6))
    np.testing.assert_allclose(point, [5.0, 0.0, 0.0])
    # The found point never leaves the range: 12 m along the leg is clipped to 5 m.
    point, s, d = geometry.closest_point_on_path(path, np.array([12.0, 0.0, 0.0]), np,
                                                 (-1.0, 5.0))
    assert (s, d) == pytest.approx((5.0, 7.0))
    # On the way back, 0.4 m from the outbound leg: 1 m behind the furthest point reached
    # (26 m) keeps it on the return leg, where the whole path would send it back 11 m.
    _, s, d = geometry.closest_point_on_path(path, np.array([15.0, 0.4, 0.0]), np, (25.0, 31.0))
    assert (s, d) == pytest.approx((26.0, 0.6))
    _, s, _ = geometry.closest_point_on_path(path, np.array([15.0, 0.4, 0.0]))
    assert s == pytest.approx(15.0)
    # Around the turn: a range reaching past the far end takes the second segment.
    _, s, d = geometry.closest_point_on_path(path, np.array([20.3, 0.5, 0.0]), np, (17.0, 23.0))
    assert (s, d) == pytest.approx((20.5, 0.3))


@settings(max_examples=60, deadline=None)
@given(monotone_paths(), points3, st.floats(0.0, 1.0))
def test_a_range_over_the_whole_path_is_the_whole_path_search(points, query, fraction):
    path = geometry.path_arrays(points)
    length = float(path.cum_len[-1])
    _, _, whole_m = geometry.closest_point_on_path(path, query)
    point, arclength_m, distance_m = geometry.closest_point_on_path(
        path, query, np, (-fraction * length, (1 + fraction) * length))
    # The same distance; the point may be another closest one where two segments tie (the
    # windowed search rounds t differently: e.g. a query above a vertex, equidistant from the
    # segments on both sides), but it is a point of the path at its arclength, that far away.
    np.testing.assert_allclose(distance_m, whole_m, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(point - query), whole_m, atol=1e-9)
    np.testing.assert_allclose(point, geometry.point_at_arclength(path, arclength_m), atol=1e-9)


def test_racing_0_progress_follows_the_flight_where_the_path_passes_itself():
    """racing_0's last leg runs 0.8 m beside its second: a search over the whole path puts
    flights along the second leg at the path's end; tracking the previous arclength does not."""
    from mjquad.world.tracks import load_track

    path = geometry.path_arrays(np.asarray(load_track("racing_0").guiding_path, float))
    s_true = np.arange(0.0, float(path.cum_len[-1]), 0.05)
    # A flight weaving up to 1.2 m around the path.
    offset = np.column_stack([np.sin(0.7 * s_true), np.cos(0.5 * s_true),
                              0.5 * np.sin(0.3 * s_true)]) * 0.8
    positions = geometry.point_at_arclength(path, s_true) + offset
    _, s_whole, _ = geometry.closest_point_on_path(path, positions)
    assert np.max(np.abs(s_whole - s_true)) > 40.0
    tracked, furthest = [], 0.0  # as the task does (mjquad.task.step)
    for position in positions:
        _, s, _ = geometry.closest_point_on_path(path, position, np, (furthest - 1.0,
                                                                      furthest + 5.0))
        tracked.append(float(s))
        furthest = max(furthest, float(s))
    tracked = np.asarray(tracked)
    # Where the whole-path search stays local, they differ only where the weave turns back
    # more than the 1 m allowed behind the furthest point.
    local = np.abs(s_whole - s_true) < 5.0
    assert np.max(np.abs(tracked - s_whole)[local]) < 0.51
    # Off by less than 2 m everywhere but the hairpin after waypoint 5 (arclength 47.8 m), whose
    # legs, 0.5 m apart, lie within the weave of each other.
    hairpin = (s_true > 47.5) & (s_true < 52.5)
    assert np.max(np.abs(tracked - s_true)[~hairpin]) < 2.0
    assert np.max(np.abs(tracked - s_true)[hairpin]) < 5.0


# ---------------------------------------------------------------- closest point, properties


@settings(max_examples=60, deadline=None)
@given(monotone_paths(), points3)
def test_closest_distance_never_exceeds_any_vertex_or_dense_sample(points, query):
    path = geometry.path_arrays(points)
    point, arclength, distance = geometry.closest_point_on_path(path, query)
    vertex_distance = np.linalg.norm(points - query, axis=-1)
    assert distance <= vertex_distance.min() + 1e-9
    dense = geometry.point_at_arclength(path, np.linspace(0.0, path.cum_len[-1], 2001))
    assert distance <= np.linalg.norm(dense - query, axis=-1).min() + 1e-9
    assert np.linalg.norm(point - query) == pytest.approx(float(distance), abs=1e-9)
    assert 0.0 <= arclength <= path.cum_len[-1] + 1e-9
    # The returned point is the path's point at the returned arclength.
    np.testing.assert_allclose(geometry.point_at_arclength(path, arclength), point, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(monotone_paths(), st.lists(st.floats(0.0, 1.0), min_size=2, max_size=12))
def test_on_path_points_map_to_themselves_with_monotone_arclength(points, fractions):
    path = geometry.path_arrays(points)
    s = np.sort(np.asarray(fractions)) * path.cum_len[-1]  # (N,) increasing arclengths
    on_path = geometry.point_at_arclength(path, s)
    point, arclength, distance = geometry.closest_point_on_path(path, on_path)
    np.testing.assert_allclose(distance, 0.0, atol=1e-9)
    np.testing.assert_allclose(point, on_path, atol=1e-9)
    np.testing.assert_allclose(arclength, s, atol=1e-9)
    assert np.all(np.diff(arclength) >= -1e-9)


# ---------------------------------------------------------------- waypoint crossing

UP = np.array([0.0, 0.0, 1.0])
CENTRE = np.zeros(3)


@pytest.mark.parametrize(
    "p_prev, p_next, tolerance, passed, distance",
    [
        ([0.3, 0.0, -1.0], [0.3, 0.0, 1.0], 0.5, True, 0.3),  # straight through, inside
        ([0.0, 0.0, -1.0], [1.0, 0.0, 1.0], 0.6, True, 0.5),  # slanted: crosses at x = 0.5
        ([0.0, 0.0, -1.0], [1.0, 0.0, 1.0], 0.4, False, 0.5),  # same, tolerance too small
        ([0.5, 0.0, -1.0], [0.5, 0.0, 1.0], 0.5, True, 0.5),  # exactly on the tolerance circle
        ([0.3, 0.0, 1.0], [0.3, 0.0, -1.0], 0.5, False, np.inf),  # wrong direction
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 2.0, False, np.inf),  # parallel, in the plane
        ([0.0, 0.0, -1.0], [1.0, 0.0, -1.0], 2.0, False, np.inf),  # parallel, behind
        ([0.0, 0.0, -1.0], [0.2, 0.0, -0.5], 2.0, False, np.inf),  # approaching, not reached
        ([0.2, 0.0, -1.0], [0.2, 0.0, 0.0], 0.5, True, 0.2),  # ends on the plane: counts
        ([0.2, 0.0, 0.0], [0.2, 0.0, 1.0], 0.5, False, np.inf),  # starts on it: already counted
    ],
)
def test_waypoint_crossing_hand_made_segments(p_prev, p_next, tolerance, passed, distance):
    got_passed, got_distance = geometry.waypoint_crossing(np.asarray(p_prev), np.asarray(p_next),
                                                          CENTRE, UP, tolerance)
    assert bool(got_passed) is passed
    assert float(got_distance) == pytest.approx(distance)


def test_waypoint_crossing_ignores_direction_length_and_broadcasts():
    p_prev = np.array([[0.0, 0.0, -1.0], [1.0, 1.0, -1.0], [0.0, 0.0, 1.0]])
    p_next = p_prev + np.array([0.0, 0.0, 2.0])
    unit = geometry.waypoint_crossing(p_prev, p_next, CENTRE, UP, 1.0)
    scaled = geometry.waypoint_crossing(p_prev, p_next, CENTRE, 7.5 * UP, 1.0)
    np.testing.assert_array_equal(unit[0], [True, False, False])
    np.testing.assert_allclose(unit[1], [0.0, np.sqrt(2.0), np.inf])
    np.testing.assert_array_equal(unit[0], scaled[0])
    np.testing.assert_allclose(unit[1], scaled[1])


@settings(max_examples=60, deadline=None)
@given(points3, points3, points3, st.floats(0.05, 3.0))
def test_crossing_point_lies_in_the_waypoint_plane(a, b, direction, tolerance):
    if np.linalg.norm(direction) < 1e-3:
        return
    passed, distance = geometry.waypoint_crossing(a, b, CENTRE, direction, tolerance)
    height_a, height_b = a @ direction, b @ direction
    crosses = height_a < 0 <= height_b
    assert np.isfinite(distance) == crosses
    if crosses:
        u = -height_a / (height_b - height_a)
        g = a + u * (b - a)
        assert abs(g @ direction) <= 1e-7 * (1 + np.abs(a).max() + np.abs(b).max()) * np.linalg.norm(direction)
        assert float(distance) == pytest.approx(np.linalg.norm(g), rel=1e-9, abs=1e-9)
        assert bool(passed) == (float(distance) <= tolerance)


# ---------------------------------------------------------------- furthest visible point


def test_wall_hides_the_rest_of_the_path():
    # Path along +x at y = 0; agent at (0, -2); a block x in [2, 4], y in [-1.5, -0.5] hides the
    # path points (t, 0) with t >= 8/3 (the line to them enters the block).
    path = geometry.path_arrays(np.array([[0.0, 0, 0], [10.0, 0, 0]]))
    sdf = lambda x: box_sdf(x, [3.0, -1.0, 0.0], [1.0, 0.5, 1.0])  # noqa: E731
    point = geometry.furthest_visible_point(path, np.array([0.0, -2.0, 0.0]), np.array(0.0), sdf,
                                            0.0, 0.5, 10.0, los_step_m=0.05)
    np.testing.assert_allclose(point, [2.5, 0.0, 0.0])


def test_corner_block_stops_the_walk_after_the_corner():
    # L-shaped path around the inner corner of a block x < 3.5, y > 0.5. From (1, 0) the line to
    # (4, y) passes x = 3.5 at height 5y/6, so it clears the block for y <= 0.6.
    path = geometry.path_arrays(np.array([[0.0, 0, 0], [4.0, 0, 0], [4.0, 4.0, 0]]))
    sdf = lambda x: box_sdf(x, [0.0, 3.0, 0.0], [3.5, 2.5, 1.0])  # noqa: E731
    point = geometry.furthest_visible_point(path, np.array([[1.0, 0.0, 0.0]]), np.array([1.0]), sdf,
                                            0.0, 0.25, 8.0, los_step_m=0.02)
    np.testing.assert_allclose(point, [[4.0, 0.5, 0.0]])


def test_clearance_shortens_the_visible_stretch_and_nothing_visible_gives_the_start():
    path = geometry.path_arrays(np.array([[0.0, 0, 0], [10.0, 0, 0]]))
    sdf = lambda x: box_sdf(x, [3.0, -1.0, 0.0], [1.0, 0.5, 1.0])  # noqa: E731
    free = geometry.furthest_visible_point(path, np.array([0.0, -2.0, 0.0]), np.array(0.0), sdf,
                                           0.0, 0.5, 10.0, los_step_m=0.05)
    wide = geometry.furthest_visible_point(path, np.array([0.0, -2.0, 0.0]), np.array(0.0), sdf,
                                           0.3, 0.5, 10.0, los_step_m=0.05)
    assert wide[0] < free[0]
    walled_in = lambda x: 0.5 - np.linalg.norm(x - np.array([0.0, -2.0, 0.0]), axis=-1)  # noqa: E731
    start = geometry.furthest_visible_point(path, np.array([0.0, -2.0, 0.0]), np.array(3.0),
                                            walled_in, 0.0, 0.5, 10.0)
    np.testing.assert_allclose(start, [3.0, 0.0, 0.0])


def test_free_space_sees_max_ahead_or_the_path_end():
    path = geometry.path_arrays(np.array([[0.0, 0, 0], [3.0, 0, 0], [3.0, 3.0, 0]]))
    open_space = lambda x: 100.0 + 0.0 * x[..., 0]  # noqa: E731
    points = geometry.furthest_visible_point(path, np.array([[0.0, 0.5, 0], [3.0, 2.0, 0]]),
                                             np.array([0.0, 5.0]), open_space, 0.0, 0.5, 2.0)
    np.testing.assert_allclose(points, [[2.0, 0.0, 0.0], [3.0, 3.0, 0.0]])


def test_segment_is_free_against_a_sphere_by_hand():
    # A sphere of radius 1 at the origin; segments from (-3, y, 0) to (3, y, 0) pass it at
    # distance |y|, so with clearance 0.2 they are free for |y| >= 1.2. With 6 samples the points
    # are at x = -2, -1, 0, 1, 2, 3, and x = 0 is the closest one. A segment that ends inside the
    # sphere is blocked (7 samples from x = -3 to 0.5: those at -0.5, 0 and 0.5 are inside); one
    # that starts inside it and leaves before its first sample (at y = 0.5, 1.03 m from the
    # centre) is free: the start does not count.
    sphere = lambda x: np.linalg.norm(x, axis=-1) - 1.0  # noqa: E731
    ys = np.array([0.0, 1.1, 1.19, 1.21, 2.0])
    start = np.stack([np.full(5, -3.0), ys, np.zeros(5)], axis=-1)
    end = start * [-1.0, 1.0, 1.0]
    free = geometry.segment_is_free(start, end, sphere, 0.2, 6)
    assert free.tolist() == [False, False, False, True, True]
    assert not geometry.segment_is_free(np.array([-3.0, 0, 0]), np.array([0.5, 0, 0]), sphere, 0.0, 7)
    assert geometry.segment_is_free(np.array([0.9, 0, 0]), np.array([0.9, 3.0, 0]), sphere, 0.0, 6)
    with pytest.raises(ValueError, match="num_samples = 0 must be at least 1"):
        geometry.segment_is_free(start, end, sphere, 0.2, 0)


# ---------------------------------------------------------------- NumPy vs JAX


def test_numpy_and_jax_agree_and_jit_and_vmap_work():
    rng = np.random.default_rng(1)
    raw = np.cumsum(rng.uniform(-1, 1, size=(8, 3)) + [1.0, 0, 0], axis=0)
    queries = rng.uniform(-2, 8, size=(64, 3))
    prev_pos, next_pos = rng.normal(size=(2, 64, 3))
    path_np = geometry.path_arrays(raw)
    path_jax = geometry.path_arrays(jnp.asarray(raw, jnp.float32), jnp)

    def sdf(x, xp):
        return box_sdf(x, [3.0, 0.5, 0.0], [0.6, 0.6, 0.6], xp)

    @jax.jit
    def jax_all(p, a, b):
        point, s, d = geometry.closest_point_on_path(path_jax, p, jnp)
        windowed = geometry.closest_point_on_path(path_jax, p, jnp,
                                                  (jnp.full(p.shape[0], 1.0), 5.0))
        visible = geometry.furthest_visible_point(path_jax, p, s, lambda x: sdf(x, jnp), 0.1, 0.25,
                                                  4.0, jnp)
        passed, crossing = geometry.waypoint_crossing(a, b, jnp.zeros(3), jnp.array([1.0, 0, 0]),
                                                      0.8, jnp)
        return point, s, d, visible, passed, crossing, windowed

    point, s, d = geometry.closest_point_on_path(path_np, queries)
    visible = geometry.furthest_visible_point(path_np, queries, s, lambda x: sdf(x, np), 0.1, 0.25, 4.0)
    passed, crossing = geometry.waypoint_crossing(prev_pos, next_pos, np.zeros(3), np.array([1.0, 0, 0]), 0.8)
    got = jax_all(jnp.asarray(queries, jnp.float32), jnp.asarray(prev_pos, jnp.float32),
                  jnp.asarray(next_pos, jnp.float32))
    np.testing.assert_allclose(got[0], point, atol=1e-5)
    np.testing.assert_allclose(got[1], s, atol=1e-4)
    np.testing.assert_allclose(got[2], d, atol=1e-5)
    # A float32 line-of-sight sample can land on the other side of a box face only for lines that
    # graze it; every other visible point is identical.
    assert np.mean(np.all(np.abs(np.asarray(got[3]) - visible) < 1e-4, axis=-1)) >= 0.95
    np.testing.assert_array_equal(got[4], passed)
    np.testing.assert_allclose(got[5], crossing, atol=1e-5)
    for a, b in zip(got[6], geometry.closest_point_on_path(path_np, queries, np, (1.0, 5.0))):
        np.testing.assert_allclose(a, b, atol=1e-4)

    # vmap over environments with their own (padded) paths equals the broadcast batch.
    stacked = np.stack([geometry.pad_path(raw, 10), geometry.pad_path(raw[:5] * 1.5, 10)])
    per_env = jax.vmap(lambda pts, p: geometry.closest_point_on_path(
        geometry.path_arrays(pts, jnp), p, jnp))(jnp.asarray(stacked, jnp.float32),
                                                  jnp.asarray(queries[:2], jnp.float32))
    broadcast = geometry.closest_point_on_path(geometry.path_arrays(stacked), queries[:2])
    for a, b in zip(per_env, broadcast):
        np.testing.assert_allclose(a, b, atol=1e-4)
