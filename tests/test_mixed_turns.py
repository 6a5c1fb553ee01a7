"""MjQuad-MixedTurns: tracks that turn sharply (right angles or a zig-zag) through tight
waypoints, with the clearances of MjQuad-MixedRandom, whose own variants the new option leaves
as they were."""

import numpy as np
import pytest

from mjquad.envs import get_spec
from mjquad.quad.params import load_platform
from mjquad.scene.random_mixed import (TURNING, MixedDistribution, sample_mixed_variant,
                                       sample_mixed_variants)
from mjquad.task.config import default_task_config
from mjquad.task.mixed_obstacles import obstacle_set, obstacles_sdf
from mjquad.world.mixed_random import HELD_OUT_FIRST_SEED

SEEDS = range(16)


@pytest.fixture(scope="module")
def bank():
    return sample_mixed_variants(SEEDS, TURNING)


def _horizontal_directions(track) -> np.ndarray:
    xy = track.waypoint_directions[:, :2]
    return xy / np.linalg.norm(xy, axis=-1, keepdims=True)


def _local_xy(variant) -> np.ndarray:
    """The start and waypoints turned back into the variant's local frame (+x: travel)."""
    c, s = np.cos(variant.yaw_rad), np.sin(variant.yaw_rad)
    points = np.vstack([variant.track.start_position, variant.track.waypoint_positions])[:, :2]
    return points @ np.array([[c, -s], [s, c]])


def test_mixed_random_variants_are_the_ones_drawn_before_turning_tracks():
    """Numbers of MjQuad-MixedRandom's seeds 3 and 1,000,001 as drawn before the turning
    option existed: with turning_probability 0 the drawing takes no extra random number."""
    assert MixedDistribution().turning_probability == 0.0
    three = sample_mixed_variant(3)
    np.testing.assert_allclose(three.track.waypoint_positions,
                               [[-2.0153840195723585, -3.722424147032532, 1.8781622470374613],
                                [0.34903657304697994, 12.124220864697488, 1.0044702505265084]],
                               rtol=0, atol=1e-12)
    assert three.yaw_rad == pytest.approx(1.3959026582909244, abs=1e-12)
    assert three.obstacles.capsule_radius_m.sum() == pytest.approx(1.478706226217183, abs=1e-12)
    held_out = sample_mixed_variant(1_000_001)
    assert len(held_out.obstacles.box_yaw_rad) == 12
    np.testing.assert_allclose(held_out.track.waypoint_positions[-1],
                               [-10.273149044762283, -6.24013194523594, 2.1799695138266655],
                               rtol=0, atol=1e-12)
    assert np.all(three.track.waypoint_tolerances_m == 1.0)


def test_turning_tracks_turn_sharply_and_keep_their_clearances(bank):
    radius = load_platform().collision_radius_m
    kinds = []
    for variant in bank:
        track = variant.track
        if "turning track" not in track.description:
            assert np.all(track.waypoint_tolerances_m == TURNING.waypoint_tolerance_m)
            continue
        tolerance = track.waypoint_tolerances_m
        assert np.all(tolerance == tolerance[0])
        assert TURNING.turn_tolerance_range_m[0] <= tolerance[0] <= TURNING.turn_tolerance_range_m[1]
        assert 4 <= len(tolerance) <= 8
        local = _local_xy(variant)
        legs = np.diff(local, axis=0)
        directions = _horizontal_directions(track)
        turn_cos = np.sum(directions[:-1] * directions[1:], axis=-1)
        if np.allclose(turn_cos, 0.0, atol=1e-9):
            kinds.append("square")  # legs alternately across and along the patch
            assert np.allclose(legs[0::2, 0], 0.0, atol=1e-9)  # across: no advance
            assert np.all(legs[1::2, 0] > 0.0) and np.allclose(legs[1::2, 1], 0.0, atol=1e-9)
        else:
            kinds.append("zigzag")  # every leg advances and swings to the other side
            assert np.all(legs[:, 0] > 0.0)
            assert np.all(np.sign(local[2:, 1]) == -np.sign(local[1:-1, 1]))
            assert np.degrees(np.arccos(turn_cos)).max() > 90.0
        points = np.vstack([track.start_position, track.waypoint_positions])
        sdf = obstacles_sdf(obstacle_set([variant.obstacles]), np.zeros(1, int), points[None])[0]
        gated = np.zeros(len(points), bool)
        gated[1 + np.asarray(variant.gate_waypoints, int)] = True
        assert sdf[~gated].min() >= radius + TURNING.waypoint_margin_m - 1e-9
        half_y = TURNING.width_m / 2 - TURNING.lateral_margin_m
        assert np.all(np.abs(local[:, 1]) <= half_y + 1e-9)
        assert np.all(np.abs(local[:, 0]) <= TURNING.length_m / 2 - TURNING.end_margin_m + 1e-9)
    assert 5 <= len(kinds) <= 16  # 70 % of 16, drawn: 8 for these seeds
    assert {"square", "zigzag"} <= set(kinds)


def test_mixed_turns_ids_and_generalize_family():
    from mjquad.evaluation.generalize import evaluate_unseen_forests
    from mjquad.evaluation.pilots import load_pilot

    world = get_spec("MjQuad-MixedTurns-v1").world(num_variants=2, first_seed=5)
    assert world.track_names == ("mixed_random_5", "mixed_random_6")
    assert "turning track" in sample_mixed_variant(5, TURNING).track.description
    evaluation = evaluate_unseen_forests(load_pilot("polynomial"), num_forests=2,
                                         family="MixedTurns",
                                         config=default_task_config(time_limit_s=3.0))
    assert evaluation.summary.track == f"mixed_turns[{HELD_OUT_FIRST_SEED}:{HELD_OUT_FIRST_SEED + 2}]"
    counts = [len(v.track.waypoint_positions) for v in
              sample_mixed_variants(range(HELD_OUT_FIRST_SEED, HELD_OUT_FIRST_SEED + 2), TURNING)]
    assert [r.waypoint_count for r in evaluation.runs] == counts
