"""Track bank padding, checkpoint placement, checkpoint store/reset statistics, track sampling."""

import types

import numpy as np
import pytest

from mjquad.task.checkpoints import (
    ResetUniforms,
    draw_reset_uniforms,
    failed_checkpoint,
    initial_checkpoint_store,
    passed_checkpoint,
    pick_checkpoint,
    pick_enabled,
    record_checkpoints,
    record_failures,
    sample_episode_starts,
)
from mjquad.task.tracks import TrackBankError, build_track_bank
from mjquad.track import list_tracks
from mjquad.world.tracks import load_track

HOVER = 1700.0  # rad/s, any value: it is only copied around


def make_track(name, path, waypoints, train=True, eval=False, scene="test", yaw=0.0):
    waypoints = np.asarray(waypoints, dtype=float)
    directions = np.diff(np.vstack([path[0], waypoints]), axis=0)
    return types.SimpleNamespace(
        name=name, scene=scene, start_position=np.asarray(path[0], float), start_yaw_rad=yaw,
        start_velocity=np.zeros(3), waypoint_positions=waypoints, waypoint_directions=directions,
        waypoint_tolerances_m=np.ones(len(waypoints)), guiding_path=np.asarray(path, float),
        train=train, eval=eval)


# An L-shaped track (10 m along +x, then 6 m along +y) and a straight one with one waypoint.
L_TRACK = make_track("l", [[0, 0, 1], [10, 0, 1], [10, 6, 1]], [[10, 0, 1], [10, 6, 1]])
STRAIGHT = make_track("straight", [[0, 0, 2], [5.5, 0, 2]], [[5.5, 0, 2]], train=False, eval=True)


def test_checkpoints_every_metre_facing_along_the_path():
    bank = build_track_bank([L_TRACK, STRAIGHT], checkpoint_spacing_m=1.0)
    # L: checkpoints at 1..15 m (16 m to the last waypoint, minus one spacing).
    assert list(bank.checkpoint_count) == [15, 4]
    np.testing.assert_allclose(bank.checkpoint_position_m[0, 2], [3, 0, 1])
    np.testing.assert_allclose(bank.checkpoint_position_m[0, 11], [10, 2, 1])
    np.testing.assert_allclose(bank.checkpoint_yaw_rad[0, [2, 11]], [0.0, np.pi / 2])
    # The first waypoint (10 m) counts as passed from the checkpoint at 10 m on.
    np.testing.assert_array_equal(bank.checkpoint_next_waypoint[0, 8:11], [0, 1, 1])
    np.testing.assert_allclose(bank.path_length_m, [16.0, 5.5])


def test_tracks_are_padded_to_common_sizes():
    bank = build_track_bank([L_TRACK, STRAIGHT])
    assert bank.waypoint_positions_m.shape == (2, 2, 3)
    assert list(bank.waypoint_count) == [2, 1]
    np.testing.assert_allclose(bank.waypoint_positions_m[1, 1], [5.5, 0, 2])  # repeated last
    assert bank.path.points.shape == (2, 3, 3)
    assert bank.checkpoint_position_m.shape == (2, 15, 3)
    np.testing.assert_array_equal(bank.train, [True, False])
    np.testing.assert_array_equal(bank.eval, [False, True])


def test_waypoint_arclengths_take_each_visit_of_a_revisited_point_in_turn():
    # The path passes (2, 0, 1) twice, at 2 m and at 2 + 2 + 2 + 2 + 2 = 10 m (a square loop):
    # its second waypoint there is the second visit, not the whole-path closest point (2 m).
    loop = make_track("loop", [[0, 0, 1], [4, 0, 1], [4, 2, 1], [2, 2, 1], [2, 0, 1], [2, -2, 1]],
                      [[2, 0, 1], [4, 2, 1], [2, 0, 1], [2, -2, 1]])
    bank = build_track_bank([loop, STRAIGHT])
    # Then the path's end, for after the last waypoint and for the padding.
    np.testing.assert_allclose(bank.progress_limit_m[0], [2.0, 6.0, 10.0, 12.0, 12.0])
    np.testing.assert_allclose(bank.progress_limit_m[1], [5.5, 5.5, 5.5, 5.5, 5.5])


@pytest.mark.parametrize("scene", ["forest", "office", "racing", "obstacle_course"])
def test_checkpoint_starts_lie_within_their_progress_limit(scene):
    """The path search ends at the next waypoint's arclength (mjquad.task.step): a checkpoint
    start must not lie past it, or the search range would not hold the start."""
    bank = build_track_bank([load_track(name, validate=False) for name in list_tracks(scene)])
    for track in range(bank.num_tracks):
        count = int(bank.checkpoint_count[track])
        start_m = float(bank.checkpoint_spacing_m) * np.arange(1, count + 1)
        limit_m = bank.progress_limit_m[track, bank.checkpoint_next_waypoint[track, :count]]
        assert np.all(start_m <= limit_m + 1e-9)


def test_bank_rejects_mixed_scenes_and_too_short_paths():
    with pytest.raises(TrackBankError, match="share a scene"):
        build_track_bank([L_TRACK, make_track("x", [[0, 0, 1], [5, 0, 1]], [[5, 0, 1]],
                                               scene="other")])
    with pytest.raises(TrackBankError, match="'tiny'"):
        build_track_bank([make_track("tiny", [[0, 0, 1], [1.5, 0, 1]], [[1.5, 0, 1]])])


def test_passing_a_checkpoint_is_detected_forward_only():
    bank = build_track_bank([L_TRACK])
    track = np.zeros(4, dtype=np.int32)
    index = passed_checkpoint(bank, track, np.array([2.95, 3.05, 2.2, 15.9]),
                              np.array([3.02, 2.95, 2.9, 16.0]))
    np.testing.assert_array_equal(index, [2, -1, -1, -1])  # 16 m is past the last checkpoint


def test_store_probability_is_ten_percent_with_seeded_uniforms():
    bank = build_track_bank([L_TRACK])
    num_envs = 20000
    store = initial_checkpoint_store(bank, num_envs, HOVER)
    rng = np.random.default_rng(7)
    uniforms = rng.random(num_envs)
    position = np.tile([3.0, 0.3, 1.2], (num_envs, 1))
    updated = record_checkpoints(
        store, np.zeros(num_envs, np.int32), np.full(num_envs, 2, np.int32), uniforms, 0.1,
        np.ones(num_envs, bool), position, np.tile([1.0, 0, 0, 0], (num_envs, 1)),
        np.tile([4.0, 0, 0], (num_envs, 1)), np.zeros((num_envs, 3)),
        np.full((num_envs, 4), 2000.0), np.zeros(num_envs, np.int32))
    stored = np.all(updated.position_m[:, 0, 2] == position, axis=-1)
    np.testing.assert_array_equal(stored, uniforms < 0.1)  # exactly the draws below 0.1
    assert abs(stored.mean() - 0.1) < 4 * np.sqrt(0.1 * 0.9 / num_envs)
    # Other checkpoints are untouched and the velocity came along.
    np.testing.assert_array_equal(updated.position_m[:, 0, 3], store.position_m[:, 0, 3])
    assert np.all(updated.velocity_mps[stored, 0, 2, 0] == 4.0)
    # A crash step never stores.
    crashed = record_checkpoints(
        store, np.zeros(num_envs, np.int32), np.full(num_envs, 2, np.int32), uniforms, 0.1,
        np.zeros(num_envs, bool), position, np.tile([1.0, 0, 0, 0], (num_envs, 1)),
        np.tile([4.0, 0, 0], (num_envs, 1)), np.zeros((num_envs, 3)),
        np.full((num_envs, 4), 2000.0), np.zeros(num_envs, np.int32))
    np.testing.assert_array_equal(crashed.position_m, store.position_m)


def test_reset_from_checkpoint_half_the_time_uniformly_over_checkpoints():
    bank = build_track_bank([L_TRACK])
    num_envs = 30000
    store = initial_checkpoint_store(bank, num_envs, HOVER)
    uniforms = draw_reset_uniforms(np.random.default_rng(11), num_envs)
    start = sample_episode_starts(bank, store, uniforms, bank.train, 0.5, HOVER,
                                  [0.2, 0.2, 0.3], [0.4, 0.5, 0.6])
    fraction = start.from_checkpoint.mean()
    assert abs(fraction - 0.5) < 4 * np.sqrt(0.25 / num_envs)
    # Default starts are at the track start, at rest, level.
    default = ~start.from_checkpoint
    np.testing.assert_allclose(start.position_m[default], np.tile([0, 0, 1.0], (default.sum(), 1)))
    # Checkpoint starts are hovers at the checkpoint path points, uniformly spread.
    positions = start.position_m[start.from_checkpoint]
    arclength = np.where(positions[:, 1] > 0, 10 + positions[:, 1], positions[:, 0])
    counts = np.bincount(np.round(arclength).astype(int) - 1, minlength=15)
    assert counts.shape == (15,)
    expected = start.from_checkpoint.sum() / 15
    assert np.all(np.abs(counts - expected) < 5 * np.sqrt(expected))
    assert np.all(start.rotor_speeds_radps == HOVER)
    # Drag within its range, uniform (mean at the centre).
    assert np.all(start.drag_coefficients >= [0.2, 0.2, 0.3])
    assert np.all(start.drag_coefficients <= [0.4, 0.5, 0.6])
    np.testing.assert_allclose(start.drag_coefficients.mean(axis=0), [0.3, 0.35, 0.45], atol=0.01)


def test_evaluation_resets_never_use_checkpoints_and_restore_stored_states():
    bank = build_track_bank([L_TRACK])
    store = initial_checkpoint_store(bank, 4, HOVER)
    uniforms = ResetUniforms(track=np.zeros(4), from_checkpoint=np.array([0.0, 0.3, 0.6, 0.9]),
                             checkpoint=np.full(4, 2.5 / 15), drag=np.zeros((4, 3)))
    start = sample_episode_starts(bank, store, uniforms, bank.train, 0.0, HOVER,
                                  np.zeros(3), np.zeros(3))
    assert not start.from_checkpoint.any()
    # A stored flying state comes back exactly, with its waypoint progress.
    velocity = np.tile([3.0, 1.0, 0.0], (4, 1))
    store = record_checkpoints(store, np.zeros(4, np.int32), np.full(4, 2, np.int32),
                               np.zeros(4), 0.1, np.ones(4, bool), np.tile([3.0, 0.2, 1.0], (4, 1)),
                               np.tile([0.0, 0, 0, 1.0], (4, 1)), velocity, np.ones((4, 3)),
                               np.full((4, 4), 1234.0), np.full(4, 1, np.int32))
    start = sample_episode_starts(bank, store, uniforms, bank.train, 0.5, HOVER,
                                  np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(start.from_checkpoint, [True, True, False, False])
    np.testing.assert_allclose(start.velocity_mps[:2], velocity[:2])
    np.testing.assert_allclose(start.rotor_speeds_radps[:2], 1234.0)
    np.testing.assert_array_equal(start.next_waypoint, [1, 1, 0, 0])
    # Progress is tracked from the start's arclength: checkpoint 2 sits at 3 m, the start at 0.
    np.testing.assert_allclose(start.arclength_m, [3.0, 3.0, 0.0, 0.0])


def test_track_sampling_uses_only_the_enabled_set_uniformly():
    enabled = np.array([True, False, True, True, False, True, True])
    uniforms = np.random.default_rng(5).random(50000)
    picked = pick_enabled(enabled, uniforms)
    counts = np.bincount(picked, minlength=7)
    assert counts[1] == counts[4] == 0
    np.testing.assert_allclose(counts[enabled] / 50000, 0.2, atol=0.01)
    assert pick_enabled(enabled, np.array([0.9999999])) == 6


def test_focused_pick_follows_the_scores_through_their_cumulative_sum():
    # Scores [0, 3, 0, 1] over 4 valid checkpoints: cumulative [0, 3, 3, 4] of a total of 4.
    scores = np.tile([0.0, 3.0, 0.0, 1.0, 5.0], (6, 1))  # the 5th slot is padding (count 4)
    uniform = np.array([0.0, 0.5, 0.74, 0.76, 0.9999999, 0.5])
    focused = np.array([True, True, True, True, True, False])
    picked = pick_checkpoint(np.full(6, 4), uniform, scores, focused)
    # u * 4 = 0, 2, 2.96 -> checkpoint 1 (cumulative 3 > it); 3.04 -> 3; rounding at 1 -> 3,
    # the last one with a score, never the padding; not focused: floor(0.5 * 4) = 2.
    np.testing.assert_array_equal(picked, [1, 1, 1, 3, 3, 2])
    # Without scores (or all zero) the pick is the thesis's uniform floor(u * count).
    np.testing.assert_array_equal(pick_checkpoint(np.full(6, 4), uniform), [0, 2, 2, 3, 3, 2])
    np.testing.assert_array_equal(
        pick_checkpoint(np.full(6, 4), uniform, np.zeros((6, 5)), focused), [0, 2, 2, 3, 3, 2])


def test_failed_checkpoint_lies_lookback_behind_the_furthest_point():
    bank = build_track_bank([L_TRACK])  # 15 checkpoints, at 1..15 m
    furthest = np.array([7.48, 2.9, 3.0, 16.0])
    index = failed_checkpoint(bank, np.zeros(4, np.int32), furthest, 2.0)
    # 5.48 m -> checkpoint 4 (5 m); 0.9 m lies before the first one -> -1; 1.0 m -> 0;
    # the path's end, 16 m -> 14 m, checkpoint 13.
    np.testing.assert_array_equal(index, [4, -1, 0, 13])
    # Without a lookback the end of the path (16 m) is past the last checkpoint (15 m): 14.
    assert failed_checkpoint(bank, np.zeros(1, np.int32), np.array([16.0]), 0.0)[0] == 14


def test_failure_scores_decay_with_every_ended_episode_and_add_where_it_failed():
    scores = np.zeros((3, 2, 4))
    scores[:, 1] = [1.0, 2.0, 0.0, 4.0]
    track = np.array([1, 1, 1], np.int32)
    ended = np.array([True, True, False])
    failed_index = np.array([2, -1, 2])  # env 0 failed past checkpoint 2, env 1 succeeded
    updated = record_failures(scores, track, ended, failed_index, 0.5)
    np.testing.assert_allclose(updated[0, 1], [0.5, 1.0, 1.0, 2.0])
    np.testing.assert_allclose(updated[1, 1], [0.5, 1.0, 0.0, 2.0])
    np.testing.assert_allclose(updated[2], scores[2])  # still flying: unchanged
    np.testing.assert_allclose(updated[:, 0], 0.0)  # other tracks' rows untouched
    np.testing.assert_allclose(scores[0, 1], [1.0, 2.0, 0.0, 4.0])  # the given array too


def test_focused_starts_come_where_the_failures_are():
    bank = build_track_bank([L_TRACK])
    num_envs = 40000
    store = initial_checkpoint_store(bank, num_envs, HOVER, keep_failures=True)
    failure_score = store.failure_score.copy()
    failure_score[:, 0, 7] = 2.0  # every env's episodes failed just past checkpoint 7 (8 m)
    store = store._replace(failure_score=failure_score)
    uniforms = draw_reset_uniforms(np.random.default_rng(3), num_envs)
    start = sample_episode_starts(bank, store, uniforms, bank.train, 0.5, HOVER,
                                  np.zeros(3), np.zeros(3), failure_focus=0.6)
    # Half the starts are checkpoint starts; 60 % of those at checkpoint 7, the rest uniform
    # over the 15: checkpoint 7 gets 0.5 * (0.6 + 0.4 / 15) of all starts, each other 0.5 * 0.4 / 15.
    at_seven = np.isclose(start.position_m[:, 0], 8.0) & np.isclose(start.position_m[:, 1], 0.0)
    expected = 0.5 * (0.6 + 0.4 / 15)
    assert abs(at_seven.mean() - expected) < 4 * np.sqrt(expected * (1 - expected) / num_envs)
    assert abs(start.from_checkpoint.mean() - 0.5) < 4 * np.sqrt(0.25 / num_envs)
    np.testing.assert_array_equal(start.checkpoint[at_seven], 7)
    # The thesis's pick ignores the scores: checkpoint 7 gets 0.5 / 15.
    uniform = sample_episode_starts(bank, store, uniforms, bank.train, 0.5, HOVER,
                                    np.zeros(3), np.zeros(3))
    assert abs((uniform.checkpoint[uniform.from_checkpoint] == 7).mean() - 1 / 15) < 0.01


def test_focused_starts_need_a_store_that_keeps_failures():
    bank = build_track_bank([L_TRACK])
    store = initial_checkpoint_store(bank, 2, HOVER)
    uniforms = draw_reset_uniforms(np.random.default_rng(0), 2)
    with pytest.raises(ValueError, match="failure_focus > 0 needs a store with failure scores"):
        sample_episode_starts(bank, store, uniforms, bank.train, 0.5, HOVER, np.zeros(3),
                              np.zeros(3), failure_focus=0.5)


def test_failure_scores_tool_finds_where_the_office_3_v0_attempt_fails():
    # The -v0 office_3 attempt misses the door of waypoint 3 (13.2 m along the path): its
    # episodes end 12-13 m along, which scores checkpoint 9 (2 m behind); README, "Where we
    # depart from the thesis".
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    result = subprocess.run(
        [sys.executable, "tools/failure_scores.py", "--track", "office_3", "--policy",
         "policies/office_3.v0_attempt.npz", "--env", "MjQuad-Office-v0", "--envs", "16",
         "--steps", "600", "--threads", "1", "--top", "1"],
        cwd=root, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith("office_3: 9600 env steps")
    top = lines[1].split()
    assert top[:4] == ["checkpoint", "9", "at", "10"]
    assert float(top[-1].rstrip("%")) > 50.0
    assert lines[2] == "  waypoints at [m]: [ 5.2  8.4 11.2 13.2 22.4 24.3]"
