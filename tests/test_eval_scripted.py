"""Evaluation of pilots with a known outcome: coasting level into a forest trunk.

The drone starts level at the trunk's y and the flight height with velocity v0 along +x and holds
hover thrust with zero body rates. With the drag not randomized, only the body-x drag c_x acts:
x(t) = x0 + v0 tau (1 - exp(-t / tau)), tau = m / c_x. The collision (SDF < collision radius r)
comes where the drone's sphere touches the trunk: x* = x_trunk - r_trunk - r.
"""

import math

import numpy as np
import pytest

import mjquad  # noqa: F401  (loads the CTBR plugin)
from mjquad.baselines import ConstantActionPilot, hover_action
from mjquad.evaluation import evaluate
from mjquad.evaluation.pilots import PolicyPilot
from mjquad.evaluation.report import markdown_summary, write_evaluation
from mjquad.policy import Policy
from mjquad.quad.params import load_platform
from mjquad.task.config import default_task_config

# trunk_005 of models/scenes/forest.xml: nothing else within reach of the line or the path.
TRUNK_XY_M = (-6.43929, 0.656215)
TRUNK_RADIUS_M = 0.284876
START_OFFSET_M = 5.0
START_SPEED_MPS = 4.0
HEIGHT_M = 1.5
PATH_OFFSET_M = 0.9  # the guiding path runs beside the trunk


@pytest.fixture(scope="module")
def trunk_track(tmp_path_factory):
    x_t, y_t = TRUNK_XY_M
    x0 = x_t - START_OFFSET_M
    y_path = y_t + PATH_OFFSET_M
    text = f"""
scene: forest
start:
  position: [{x0}, {y_t}, {HEIGHT_M}]
  velocity: [{START_SPEED_MPS}, 0, 0]
waypoints:
  - position: [{x_t + 3.0}, {y_path}, {HEIGHT_M}]
    direction: [1, 0, 0]
    tolerance: 1.0
guiding_path:
  - [{x0}, {y_path}, {HEIGHT_M}]
  - [{x_t + 3.5}, {y_path}, {HEIGHT_M}]
"""
    path = tmp_path_factory.mktemp("tracks") / "trunk_line.yaml"
    path.write_text(text)
    return path


def expected_crash():
    platform = load_platform()
    tau_s = platform.mass_kg / platform.drag_coeff_n_s_per_m[0]
    x_crash = TRUNK_XY_M[0] - TRUNK_RADIUS_M - platform.collision_radius_m
    travel = x_crash - (TRUNK_XY_M[0] - START_OFFSET_M)
    t_crash = -tau_s * math.log(1.0 - travel / (START_SPEED_MPS * tau_s))
    return x_crash, t_crash


def fixed_drag_config(**overrides):
    return default_task_config(randomize_drag=False, **overrides)


def test_coasting_into_a_trunk_crashes_at_the_computed_place_and_time(trunk_track):
    x_crash, t_crash = expected_crash()
    assert t_crash == pytest.approx(1.366, abs=0.002)  # the numbers of the module docstring
    evaluation = evaluate(ConstantActionPilot(), str(trunk_track), runs=2, seed=3,
                          config=fixed_drag_config())
    summary = evaluation.summary
    assert summary.success_rate == 0.0 and summary.best_time_s is None
    for run in evaluation.runs:
        assert run.outcome == "collision"
        assert run.waypoints_passed == 0
        # One control step at ~3.5 m/s is 3.5 cm; the baked SDF adds ~1 cm.
        assert run.end_time_s == pytest.approx(t_crash, abs=0.015)
        x, y, z = run.end_position_m
        assert x == pytest.approx(x_crash, abs=0.05)
        assert y == pytest.approx(TRUNK_XY_M[1], abs=1e-3)
        assert z == pytest.approx(HEIGHT_M, abs=1e-3)
        assert run.min_clearance_m < 0.0
        assert run.max_speed_mps == pytest.approx(START_SPEED_MPS, abs=1e-6)
    assert len(summary.crashes) == 2 and summary.crashes[0][0] == "collision"


def test_a_policy_file_flies_through_the_same_code(trunk_track, tmp_path):
    """A policy whose output is the hover action (zero weights) crashes like the scripted pilot;
    its 34 inputs select the depth observation."""
    platform = load_platform()
    action = hover_action(platform).astype(np.float32)
    policy = Policy(layers=[(np.zeros((34, 8)), np.zeros(8)), (np.zeros((8, 4)), action)],
                    activation="relu", log_std=np.zeros(4), obs_mean=np.zeros(34),
                    obs_var=np.ones(34))
    file = policy.save(tmp_path / "hover.npz")
    pilot = PolicyPilot(Policy.load(file))
    assert pilot.observation == "depth"
    evaluation = evaluate(pilot, str(trunk_track), runs=1, config=fixed_drag_config())
    _, t_crash = expected_crash()
    assert evaluation.runs[0].outcome == "collision"
    assert evaluation.runs[0].end_time_s == pytest.approx(t_crash, abs=0.015)


def test_drag_randomization_varies_runs_and_a_seed_reproduces_them(trunk_track, tmp_path):
    first = evaluate(ConstantActionPilot(), str(trunk_track), runs=3, seed=7)
    again = evaluate(ConstantActionPilot(), str(trunk_track), runs=3, seed=7)
    assert first.summary == again.summary
    times = [run.end_time_s for run in first.runs]
    assert len(set(times)) > 1  # drag drawn in nominal * [0.5, 1.5]: different crash times
    platform = load_platform()
    x_crash, _ = expected_crash()
    distance = x_crash - (TRUNK_XY_M[0] - START_OFFSET_M)
    spread = platform.drag_randomization_rel

    def crash_time(drag_coeff):
        tau_s = platform.mass_kg / drag_coeff
        return -tau_s * math.log(1.0 - distance / (START_SPEED_MPS * tau_s))

    nominal = platform.drag_coeff_n_s_per_m[0]
    earliest, latest = crash_time((1 - spread) * nominal), crash_time((1 + spread) * nominal)
    for run in first.runs:  # less drag: earlier crash
        assert earliest - 0.015 <= run.end_time_s <= latest + 0.015
    paths = write_evaluation(tmp_path / "out", first.summary, first.runs)
    rows = paths["csv"].read_text().strip().splitlines()
    assert len(rows) == 1 + 3 and rows[0].startswith("run,seed,outcome")
    assert "| trunk_line | constant | 3 | 0% |" in markdown_summary([first.summary])
