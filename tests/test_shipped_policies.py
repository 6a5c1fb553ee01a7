"""The shipped perception-aware policy of each scene family's track 0 still finishes its track in
at least 90 % of 30 evaluation runs (the bar of policies/README.md), and forest_0 at least 90 % of
its mean speed, so that a change of the task, the observation or the physics that breaks or slows
them cannot land unnoticed."""

import pytest

from mjquad.evaluation.evaluate import evaluate
from mjquad.paths import policies_dir

FAMILY_TRACKS = ("forest_0", "office_0", "racing_0", "obstacle_course_0")
# Mean speed (m/s) of the shipped policies over the 30 runs of the test below;
# a change that slows a policy by more than 10 % fails below. Raise these when faster ones ship.
SHIPPED_MEAN_SPEED_MPS = {"forest_0": 13.83}  # measured over these 30 runs (13.835)


@pytest.mark.parametrize("track", FAMILY_TRACKS)
def test_shipped_policy_finishes_its_track_in_at_least_90_percent_of_30_runs(track):
    summary = evaluate(str(policies_dir() / f"{track}.npz"), track, runs=30, nthread=2).summary
    assert summary.runs == 30
    assert summary.success_rate >= 0.9, (track, summary.success_rate, summary.crashes[:3])
    if track in SHIPPED_MEAN_SPEED_MPS:
        assert summary.mean_speed_mps >= 0.9 * SHIPPED_MEAN_SPEED_MPS[track], (
            track, summary.mean_speed_mps)
