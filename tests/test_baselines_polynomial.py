"""The polynomial baseline: feasible time scaling, and it finishes an easy track."""

import numpy as np
import mjquad  # noqa: F401
from mjquad.baselines.polynomial import (PolynomialSettings, is_feasible, plan_polynomial,
                                         required_limits)
from mjquad.evaluation import evaluate
from mjquad.quad.params import load_platform
from mjquad.world.tracks import load_track


def test_time_scale_is_the_fastest_feasible_one():
    platform, settings = load_platform(), PolynomialSettings()
    plan = plan_polynomial(load_track("office_0"), platform, settings)
    nominal = plan.polynomial.time_scaled(1.0 / plan.time_scale)
    samples = required_limits(nominal, platform, settings.check_dt_s)
    assert is_feasible(plan.time_scale, samples, platform, settings)
    assert not is_feasible(plan.time_scale / 1.02, samples, platform, settings)
    knots = plan.polynomial.evaluate(plan.polynomial.knot_times_s)
    track = load_track("office_0")
    for waypoint in track.waypoint_positions:  # every waypoint is a knot
        assert np.min(np.linalg.norm(knots - waypoint, axis=-1)) < 1e-6


def test_polynomial_baseline_finishes_an_easy_track():
    """office_0: a straight corridor, four waypoints."""
    track = load_track("office_0")
    length_m = float(np.sum(np.linalg.norm(np.diff(track.guiding_path, axis=0), axis=-1)))
    evaluation = evaluate("polynomial", "office_0", runs=3, seed=0)
    summary = evaluation.summary
    assert summary.success_rate == 1.0
    assert summary.mean_waypoints_passed == 4
    # Bounded by the fastest speed flown and by a crawl at 5 m/s.
    assert length_m / summary.max_speed_mps < summary.best_time_s
    assert summary.best_time_s <= summary.mean_time_s < length_m / 5.0
    assert summary.min_clearance_m > 0.0
    assert summary.max_speed_mps < 15.0
