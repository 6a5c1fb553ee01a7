"""The compiled line-of-sight walk (mjquad/sdf/line_of_sight.c) picks exactly the visible
guiding-path point that the NumPy expression picks (furthest_visible_point with samples_ahead,
segment_is_free and sdf_value), on the shipped scenes and on any grid and paths, although it stops
early and skips the samples that the field's Lipschitz bound proves clear."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mjquad.sdf.grid as grid
from mjquad.task.config import default_task_config
from mjquad.task.step import _furthest_visible_point_compiled, visibility_clearance_m
from mjquad.task.tracks import track_path
from mjquad.world.task_world import load_task_world
from mjquad.track import geometry
from mjquad.track.geometry import pad_path, path_arrays


def numpy_visible_points(config, context, path, position_m, arclength_m):
    with np.errstate(invalid="ignore"):  # the infinite position: inf - inf
        return geometry.furthest_visible_point(
            path, position_m, arclength_m,
            lambda points: grid.sdf_value(context.sdf_values, context.sdf_origin_m,
                                          context.sdf_spacing_m, points),
            visibility_clearance_m(config, context), config.visible_point_step_m,
            config.visible_point_max_ahead_m, np, los_step_m=config.visible_point_los_step_m)


def flight_positions(context, rng, count):
    """Positions along the tracks' paths with offsets of up to 1.5 m (many near obstacles),
    a few outside the grid, one NaN and one infinite; with their tracks and arclengths."""
    bank = context.bank
    track_id = rng.integers(0, bank.num_tracks, size=count).astype(np.int32)
    path = track_path(bank, track_id)
    along = rng.uniform(-1.0, bank.path_length_m[track_id] + 1.0)
    positions = geometry.point_at_arclength(path, along) + rng.uniform(-1.5, 1.5, (count, 3))
    positions[:8] += rng.uniform(-300.0, 300.0, (8, 3))  # outside the grid: border values
    positions[8] = [np.nan, 0.0, 1.0]
    positions[9] = [np.inf, 0.0, 1.0]
    _, arclength_m, _ = geometry.closest_point_on_path(path, positions)
    return track_id, path, positions, arclength_m


@pytest.mark.parametrize("variant", ["depth", "privileged"])  # clearance 0.25 m and 0.5 m
@pytest.mark.parametrize("scene_track", ["forest_0", "office_0"])
def test_visible_points_equal_the_numpy_expression_on_shipped_scenes(scene_track, variant):
    config = default_task_config(observation=variant)
    context = load_task_world([scene_track], config).context
    track_id, path, positions, arclength_m = flight_positions(context, np.random.default_rng(4),
                                                              1500)
    got = _furthest_visible_point_compiled(config, context, track_id, positions, arclength_m, 2)
    want = numpy_visible_points(config, context, path, positions, arclength_m)
    assert got is not None and got.shape == (1500, 3)
    np.testing.assert_array_equal(got, want)
    # The sample holds blocked, partly and fully visible lines (NaN: nothing but the start).
    points, _ = geometry.samples_ahead(path, arclength_m, config.visible_point_step_m,
                                       config.visible_point_max_ahead_m)
    index = np.argmax(np.all(points == want[:, None, :], axis=-1), axis=-1)
    assert index[8] == 0
    assert (index == 0).sum() > 10 and (index == points.shape[1] - 1).sum() > 100
    assert ((index > 0) & (index < points.shape[1] - 1)).sum() > 100


def test_threads_and_batch_splits_do_not_change_the_answer():
    config = default_task_config()
    context = load_task_world(["forest_0"], config).context
    track_id, _, positions, arclength_m = flight_positions(context, np.random.default_rng(5), 700)
    one = _furthest_visible_point_compiled(config, context, track_id, positions, arclength_m, 1)
    for nthread in (2, 3, 64):
        np.testing.assert_array_equal(
            _furthest_visible_point_compiled(config, context, track_id, positions, arclength_m,
                                             nthread), one)


def sphere_field(rng, shape, spacing_m):
    """Exact distances (m) to a few random spheres, sampled at the voxel centres (float32)."""
    centres = rng.uniform(0.0, 1.0, (4, 3)) * (np.array(shape) - 1) * spacing_m
    radii = rng.uniform(0.2, 1.0, 4) * spacing_m * min(shape)
    axes = [spacing_m * np.arange(n) for n in shape]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), -1)[..., None, :]  # (nx, ny, nz, 1, 3)
    return (np.linalg.norm(points - centres, axis=-1) - radii).min(-1).astype(np.float32)


def compiled_visible_points(values, origin, spacing_m, paths, path_id, viewers, arclength_m,
                            clearance_m, step_m, max_ahead_m, los_step_m, nthread=1):
    """The compiled walk with the target and sample counts that furthest_visible_point uses."""
    num_targets = int(np.ceil(max_ahead_m / step_m)) + 1
    num_samples = int(np.ceil(max_ahead_m / los_step_m)) + 1
    return grid.furthest_visible_point_compiled(values, origin, spacing_m, paths, path_id,
                                                viewers, arclength_m, clearance_m, step_m,
                                                num_targets, num_samples, nthread)


def reference_visible_points(values, origin, spacing_m, paths, path_id, viewers, arclength_m,
                             clearance_m, step_m, max_ahead_m, los_step_m):
    return geometry.furthest_visible_point(
        track_path_of(paths, path_id), viewers, arclength_m,
        lambda points: grid.sdf_value(values, origin, spacing_m, points), clearance_m, step_m,
        max_ahead_m, np, los_step_m=los_step_m)


def track_path_of(paths, path_id):
    return geometry.PathArrays(*(field[path_id] for field in paths))


def random_paths(rng, count, origin, extent):
    """count polylines of 2 to 6 vertices (some repeated) inside and around the grid, padded."""
    lengths = rng.integers(2, 7, count)
    vertices = [origin + rng.uniform(-0.2, 1.2, (n, 3)) * extent for n in lengths]
    vertices[0] = np.repeat(vertices[0][:1], 3, axis=0)  # a path of zero length
    return path_arrays(np.stack([pad_path(v, 7) for v in vertices]))


@settings(max_examples=60, deadline=None)
@given(shape=st.tuples(*[st.integers(2, 12)] * 3), seed=st.integers(0, 2**32 - 1),
       spacing_m=st.floats(0.05, 2.0), rough=st.booleans(), clearance_quantile=st.floats(0.0, 0.6),
       step_rel=st.floats(0.02, 0.5), num_steps=st.floats(0.5, 12.0),
       los_rel=st.floats(0.05, 1.0))
def test_equal_to_the_numpy_expression_for_any_grid_and_paths(shape, seed, spacing_m, rough,
                                                              clearance_quantile, step_rel,
                                                              num_steps, los_rel):
    rng = np.random.default_rng(seed)
    if rough:  # steep and noisy: the bound proves little
        values = rng.normal(0.0, 2.0, shape).astype(np.float32)
    else:  # a distance field: most samples are proved, the rest sit near the clearance
        values = sphere_field(rng, shape, spacing_m)
    origin = rng.uniform(-5.0, 5.0, 3)
    extent = (np.array(shape) - 1) * spacing_m
    paths = random_paths(rng, 5, origin, extent)
    path_id = rng.integers(0, 5, 200)
    viewers = origin + rng.uniform(-0.2, 1.2, (200, 3)) * extent
    arclength_m = rng.uniform(-1.0, 1.1, 200) * paths.cum_len[path_id, -1]
    step_m = float(step_rel * np.linalg.norm(extent))
    max_ahead_m, los_step_m = num_steps * step_m, max(los_rel, 0.05) * num_steps * step_m
    # A clearance among the values the lines read, so that many samples lie close to it.
    targets, _ = geometry.samples_ahead(track_path_of(paths, path_id), arclength_m, step_m,
                                        max_ahead_m)
    u = np.linspace(0.0, 1.0, 9)[1:, None]
    samples = viewers[:, None, None] + u * (targets[:, :, None] - viewers[:, None, None])
    clearance_m = float(np.quantile(grid.sdf_value(values, origin, spacing_m, samples),
                                    clearance_quantile))
    args = (values, origin, spacing_m, paths, path_id, viewers, arclength_m, clearance_m, step_m,
            max_ahead_m, los_step_m)
    got = compiled_visible_points(*args)
    np.testing.assert_array_equal(got, reference_visible_points(*args))


def test_samples_exactly_at_the_clearance_count_as_free():
    # A field rising 1 m per metre along z, exact in float32, and a path down a slope from the
    # viewer with targets on its vertices: a line whose lowest sample reads exactly the clearance
    # is free, a hair lower is blocked.
    spacing_m, shape = 0.5, (9, 9, 9)
    values = np.broadcast_to(spacing_m * np.arange(9, dtype=np.float32), shape).copy()
    paths = path_arrays(np.array([[[1.0, 1.0, 3.0], [2.0, 1.0, 2.0], [3.0, 1.0, 1.0]]]))
    step_m = float(paths.seg_len[0, 0])  # sqrt(2): the targets are the vertices
    viewers, path_id, arclength_m = np.array([[1.0, 1.0, 3.0]]), np.zeros(1, int), np.zeros(1)
    for clearance_m, want in [(1.0, [3.0, 1.0, 1.0]), (1.0 + 1e-12, [2.0, 1.0, 2.0]),
                              (2.0 + 1e-12, [1.0, 1.0, 3.0])]:
        args = (values, np.zeros(3), spacing_m, paths, path_id, viewers, arclength_m, clearance_m,
                step_m, 2 * step_m, 2 * step_m / 2.5)  # 3 targets, 4 samples per line
        np.testing.assert_array_equal(compiled_visible_points(*args), [want])
        np.testing.assert_array_equal(reference_visible_points(*args), [want])


def test_proof_bounds_are_the_largest_neighbour_differences():
    rng = np.random.default_rng(6)
    values = rng.normal(0.0, 1.0, (5, 6, 7)).astype(np.float32)
    bounds = grid._proof_bounds(values, 0.25)
    for axis in range(3):
        steepest = np.abs(np.diff(values.astype(np.float64), axis=axis)).max() / 0.25
        assert steepest <= bounds[axis] <= steepest * (1 + 1e-8)
    assert 1e-6 < bounds[3] < 1e-5
    # A NaN voxel proves nothing: the changes become infinite.
    broken = values.copy()
    broken[2, 3, 4] = np.nan
    assert np.all(np.isinf(grid._proof_bounds(broken, 0.25)[:3]))


def test_the_compiled_walk_is_built_and_used_only_where_it_applies():
    assert grid._compiled_visible_point() is not None
    values = np.zeros((3, 3, 3), np.float32)
    paths = path_arrays(np.array([[[0.0, 0, 0], [1.0, 0, 0]]]))
    viewers, path_id, arclength_m = np.zeros((2, 3)), np.zeros(2, np.int32), np.zeros(2)

    def compiled(values=values, paths=paths, path_id=path_id, viewers=viewers):
        return grid.furthest_visible_point_compiled(values, np.zeros(3), 1.0, paths, path_id,
                                                    viewers, arclength_m, 0.0, 0.5, 3, 3)

    assert compiled() is not None
    assert compiled(values=values.astype(np.float64)) is None
    assert compiled(viewers=viewers.astype(np.float32)) is None
    assert compiled(viewers=viewers[None]) is None
    assert compiled(path_id=np.array([0, 1])) is None  # no path 1: NumPy's IndexError decides
    assert compiled(path_id=np.array([0.0, 0.0])) is None
