"""The polynomial baseline: feasible time scaling, and it finishes an easy track."""

import numpy as np
import pytest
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


def test_mean_speed_cap_slows_the_plan_to_that_mean_speed():
    platform, track = load_platform(), load_track("forest_0")
    fastest = plan_polynomial(track, platform)
    capped = plan_polynomial(track, platform, PolynomialSettings(mean_speed_cap_mps=4.0))
    times = np.arange(0.0, capped.duration_s, 0.005)
    mean_speed = np.mean(np.linalg.norm(capped.polynomial.evaluate(times, 1), axis=-1))
    assert mean_speed == pytest.approx(4.0, rel=1e-3)
    assert capped.time_scale > fastest.time_scale  # slower than the fastest feasible plan
    # A cap above the fastest plan's mean speed leaves it as it is.
    loose = plan_polynomial(track, platform, PolynomialSettings(mean_speed_cap_mps=50.0))
    assert loose.time_scale == fastest.time_scale
    # Flown: forest_0 at 5 m/s (measured 5.000 over 2 runs; uncapped 7.80 m/s, best 7.32 s).
    summary = evaluate("polynomial@5", "forest_0", runs=2, seed=0).summary
    assert summary.success_rate == 1.0
    assert summary.mean_speed_mps == pytest.approx(5.0, rel=0.01)


@pytest.mark.parametrize("spec, shown", [("polynomial@0", "'0'"), ("polynomial@fast", "'fast'"),
                                         ("polynomial@nan", "'nan'")])
def test_a_bad_polynomial_speed_is_named(spec, shown):
    from mjquad.evaluation.pilots import PilotError, load_pilot

    with pytest.raises(PilotError, match=rf"^'{spec}': the mean speed after 'polynomial@' must "
                                         rf"be a number of m/s > 0, got {shown}$"):
        load_pilot(spec)
