"""Every shipped perception-aware policy that reached the bar of policies/README.md (at least 29
of 30 runs on its track) still finishes its track in at least 90 % of 30 evaluation runs and keeps
at least 90 % of its mean speed, so that a change of the task, the observation or the physics
that breaks or slows one of them cannot land unnoticed. The speed-capped generalizing policy is
held the same way on three shipped forests it never trained on, the long-schedule one and its
fine-tune at 12 m/s on forest_0 and office_0, the indoor one on held-out worlds of its family, and
the minimum-time RL baselines of the racing tracks and office_3 on theirs."""

import pytest

from mjquad.evaluation.evaluate import evaluate
from mjquad.evaluation.generalize import evaluate_unseen_forests
from mjquad.evaluation.pilots import evaluation_config, load_pilot
from mjquad.paths import policies_dir

# Mean speed (m/s) of each shipped policy over the 30 runs of the test below, as measured when it
# shipped (`mjquad eval --policy policies/<track>.npz --track <track> --runs 30` flies the same
# runs); a change that slows a policy by more than 10 % fails below. Raise these when faster ones
# ship. obstacle_course_2, whose shipped attempt is at 0 %, is not here.
SHIPPED_MEAN_SPEED_MPS = {
    "forest_0": 17.02, "forest_1": 17.93, "forest_2": 11.58, "forest_3": 14.62,
    "office_0": 15.11, "office_1": 8.07, "office_2": 8.65, "office_3": 5.79,
    "racing_0": 10.35, "racing_1": 11.33, "racing_2": 9.46, "racing_3": 10.88,
    "obstacle_course_0": 8.02, "obstacle_course_1": 7.84, "obstacle_course_3": 8.67,
}
# forest_0.randomized.npz under its training randomization, `mjquad eval --runs 30` when it shipped.
RANDOMIZED_FOREST_0_MEAN_SPEED_MPS = 13.74
# policies/mixed_random.cap15.npz, trained on procedural mixed worlds only, on shipped forests it
# has never seen: `mjquad eval --policy policies/mixed_random.cap15.npz --track <track> --runs 10`
# (the runs of the test below) gave 10/10 on each at these mean speeds when it shipped.
GENERALIZING_CAP15_MEAN_SPEED_MPS = {"forest_0": 6.37, "forest_1": 6.49, "forest_3": 6.27}
# policies/mixed_random.800m.npz (the generalizing recipe with an 800M-step schedule), trained on
# procedural mixed worlds only: `mjquad generalize --tracks forest_0 office_0 --track-runs 30`
# gave 30/30 on each at these mean speeds when it shipped (README, Generalization).
GENERALIZING_800M_MEAN_SPEED_MPS = {"forest_0": 13.12, "office_0": 14.25}
# policies/mixed_random.800m.ft12.npz (the 800M policy fine-tuned with the limit at 12 m/s):
# `mjquad generalize --tracks forest_0 office_0 --track-runs 30` gave 30/30 on each at these mean
# speeds when it shipped (README, Generalization, "Fine-tuned with the critic warmed").
GENERALIZING_FT12_MEAN_SPEED_MPS = {"forest_0": 11.18, "office_0": 12.10}
# policies/mixed_indoor.npz (trained on MjQuad-MixedIndoor-v1) on the first 20 held-out variants
# of its family (`evaluate_unseen_forests(..., num_forests=20, family="MixedIndoor")`, the first
# 20 worlds of `mjquad generalize --family MixedIndoor --forests 100`): 15 of 20 at this mean
# speed when it shipped; 74 % of all 100.
INDOOR_HELD_OUT_20_SUCCESSES, INDOOR_HELD_OUT_20_MEAN_SPEED_MPS = 15, 7.48
# policies/<track>.privileged.npz (minimum-time RL, JAX PPO on -v1 with the success-gated limit;
# office_3's with the path point ranked by the direction of flight), `mjquad eval --policy
# policies/<track>.privileged.npz --track <track> --runs 30` when they shipped: 30/30 each at these
# mean speeds; the test below flies the first 10 of those runs.
MIN_TIME_RL_MEAN_SPEED_MPS = {"racing_0": 11.50, "racing_2": 10.64, "racing_3": 4.76,
                              "office_3": 6.00}


def assert_keeps_90_percent(summary, shipped_mean_speed_mps: float, track: str):
    """At least 90 % of the runs succeed, at a mean speed of at least 90 % of the shipped one."""
    assert summary.success_rate >= 0.9, (track, summary.success_rate, summary.crashes[:3])
    assert summary.mean_speed_mps >= 0.9 * shipped_mean_speed_mps, (track, summary.mean_speed_mps)


@pytest.mark.parametrize("track", sorted(SHIPPED_MEAN_SPEED_MPS))
def test_shipped_policy_keeps_its_success_and_speed_over_30_runs(track):
    summary = evaluate(str(policies_dir() / f"{track}.npz"), track, runs=30, nthread=2).summary
    assert summary.runs == 30
    assert_keeps_90_percent(summary, SHIPPED_MEAN_SPEED_MPS[track], track)


def test_randomization_trained_forest_0_policy_keeps_its_speed_under_its_training_randomization():
    """policies/forest_0.randomized.npz is flown, as `mjquad eval` flies it, under the randomized
    dynamics, latency and sensor noise that its stored task holds: 30/30 at 13.74 m/s when it
    shipped (README, "How robust is a policy?"); over 10 of those runs it keeps 90 % of both."""
    pilot = load_pilot(str(policies_dir() / "forest_0.randomized.npz"))
    config = evaluation_config(pilot)
    assert (config.mass_randomization_fraction, config.control_latency_max_steps,
            config.depth_noise_std_fraction, config.wind_force_max_n) == (0.15, 2, 0.05, 0.75)
    summary = evaluate(pilot, "forest_0", runs=10, nthread=2).summary
    assert_keeps_90_percent(summary, RANDOMIZED_FOREST_0_MEAN_SPEED_MPS, "forest_0")


@pytest.mark.parametrize("track", sorted(GENERALIZING_CAP15_MEAN_SPEED_MPS))
def test_capped_generalizing_policy_flies_unseen_shipped_forests(track):
    summary = evaluate(str(policies_dir() / "mixed_random.cap15.npz"), track, runs=10, nthread=2).summary
    assert_keeps_90_percent(summary, GENERALIZING_CAP15_MEAN_SPEED_MPS[track], track)


@pytest.mark.parametrize("track", sorted(GENERALIZING_800M_MEAN_SPEED_MPS))
def test_long_schedule_generalizing_policy_flies_unseen_shipped_tracks(track):
    summary = evaluate(str(policies_dir() / "mixed_random.800m.npz"), track, runs=10, nthread=2).summary
    assert summary.runs == 10
    assert_keeps_90_percent(summary, GENERALIZING_800M_MEAN_SPEED_MPS[track], track)


@pytest.mark.parametrize("track", sorted(GENERALIZING_FT12_MEAN_SPEED_MPS))
def test_generalizing_policy_fine_tuned_at_12_mps_flies_unseen_shipped_tracks(track):
    summary = evaluate(str(policies_dir() / "mixed_random.800m.ft12.npz"), track, runs=10,
                       nthread=2).summary
    assert summary.runs == 10
    assert_keeps_90_percent(summary, GENERALIZING_FT12_MEAN_SPEED_MPS[track], track)


def test_indoor_policy_flies_held_out_worlds_of_its_family():
    """One success fewer than when it shipped is allowed (a change of one world's outcome), not
    two; the speed keeps 90 %."""
    summary = evaluate_unseen_forests(str(policies_dir() / "mixed_indoor.npz"), num_forests=20,
                                      family="MixedIndoor", nthread=2).summary
    assert summary.runs == 20
    successes = round(summary.success_rate * summary.runs)
    assert successes >= INDOOR_HELD_OUT_20_SUCCESSES - 1, (successes, summary.crashes[:3])
    assert summary.mean_speed_mps >= 0.9 * INDOOR_HELD_OUT_20_MEAN_SPEED_MPS, summary.mean_speed_mps


@pytest.mark.parametrize("track", sorted(MIN_TIME_RL_MEAN_SPEED_MPS))
def test_minimum_time_rl_baseline_keeps_its_success_and_speed(track):
    summary = evaluate(str(policies_dir() / f"{track}.privileged.npz"), track, runs=10,
                       nthread=2).summary
    assert summary.runs == 10
    assert_keeps_90_percent(summary, MIN_TIME_RL_MEAN_SPEED_MPS[track], track)
