"""Success on unseen procedural worlds by world feature (mjquad.evaluation.world_features,
`mjquad generalize --by-feature`): the features of hand-made variants worked out by hand, the
tercile and yes/no split of hand-made runs, and the command's files."""

import csv
import types

import numpy as np
import pytest

from mjquad.evaluation.metrics import RunResult
from mjquad.evaluation.world_features import (markdown_feature_rows, success_by_feature,
                                              world_features)
from mjquad.scene.random_forest import ForestVariant
from mjquad.scene.random_mixed import MixedVariant
from mjquad.task.mixed_obstacles import TrackObstacles


def l_shaped_track():
    """Start at (0, 0, 1) facing -y (yaw -90 deg), waypoints (10, 0, 1) and (10, 10, 3): one
    90 deg turn, 2 m of height span, a guiding path of 10 + sqrt(104) m."""
    return types.SimpleNamespace(
        start_position=np.array([0.0, 0.0, 1.0]), start_yaw_rad=-np.pi / 2,
        waypoint_positions=np.array([[10.0, 0.0, 1.0], [10.0, 10.0, 3.0]]),
        guiding_path=np.array([[0.0, 0.0, 1.0], [5.0, 0.0, 1.0], [10.0, 0.0, 1.0],
                               [10.0, 10.0, 3.0]]))


def test_features_of_a_forest_and_of_a_mixed_world():
    forest = ForestVariant(seed=0, trunk_xy_m=np.zeros((3, 2)), trunk_radius_m=np.full(3, 0.2),
                           track=l_shaped_track(), density_per_m2=0.05, min_gap_m=1.5)
    features = world_features(forest)
    assert features == pytest.approx({
        "trunk density [1/m²]": 0.05, "waypoints": 2.0, "sharpest turn [deg]": 90.0,
        "height span [m]": 2.0, "guiding path length [m]": 10.0 + np.sqrt(104.0),
        "start heading [deg]": 270.0, "trunks": 3.0, "minimum gap [m]": 1.5})
    obstacles = TrackObstacles(
        capsule_start_m=np.zeros((4, 3)), capsule_end_m=np.ones((4, 3)),
        capsule_radius_m=np.full(4, 0.1), box_centre_m=np.zeros((6, 3)),
        box_half_m=np.ones((6, 3)), box_yaw_rad=np.zeros(6), ceiling_m=4.5)
    mixed = MixedVariant(seed=0, obstacles=obstacles, track=l_shaped_track(), yaw_rad=0.3,
                         density_per_m2=0.02, gate_waypoints=(1,))
    features = world_features(mixed)
    assert features["trunks"] == 4.0 and features["boxes"] == 6.0
    assert features["gates"] is True and features["ceiling"] is True
    assert "minimum gap [m]" not in features
    no_ceiling = mixed._replace(obstacles=obstacles._replace(ceiling_m=None), gate_waypoints=())
    assert world_features(no_ceiling)["gates"] is False
    assert world_features(no_ceiling)["ceiling"] is False


def run(index: int, success: bool, speed_mps: float) -> RunResult:
    return RunResult(run=index, seed=index, outcome="success" if success else "collision",
                     success=success, flight_time_s=None, end_time_s=1.0,
                     mean_speed_mps=speed_mps, max_speed_mps=speed_mps, min_clearance_m=0.1,
                     waypoints_passed=0, waypoint_count=2, end_position_m=(0.0, 0.0, 0.0))


def test_runs_split_into_terciles_and_yes_no_groups():
    # Six worlds, two runs each (runs 2 w and 2 w + 1 on world w). Terciles of the densities
    # 0.01 .. 0.06: the 1/3 and 2/3 quantiles are 0.0267 and 0.0433, so the groups hold worlds
    # {0, 1}, {2, 3}, {4, 5}.
    outcomes = [(True, 4.0), (True, 6.0), (True, 5.0), (False, 3.0),  # worlds 0, 1
                (False, 2.0), (False, 2.0), (True, 8.0), (False, 4.0),  # worlds 2, 3
                (True, 9.0), (True, 9.0), (True, 7.0), (False, 5.0)]  # worlds 4, 5
    runs = [run(i, success, speed) for i, (success, speed) in enumerate(outcomes)]
    features = [{"density": 0.01 * (w + 1), "ceiling": w % 2 == 0} for w in range(6)]
    rows = success_by_feature("p", runs, features, runs_per_world=2)
    assert [(r.feature, r.group, r.worlds, r.runs) for r in rows] == [
        ("density", "0.01–0.02", 2, 4), ("density", "0.03–0.04", 2, 4),
        ("density", "0.05–0.06", 2, 4), ("ceiling", "yes", 3, 6), ("ceiling", "no", 3, 6)]
    assert [r.success_rate for r in rows] == pytest.approx([0.75, 0.25, 0.75, 4 / 6, 3 / 6])
    assert [r.mean_speed_mps for r in rows] == pytest.approx([
        4.5, 4.0, 7.5, (4 + 6 + 2 + 2 + 9 + 9) / 6,  # ceiling: worlds 0, 2, 4
        (5 + 3 + 8 + 4 + 7 + 5) / 6])
    table = markdown_feature_rows(rows).splitlines()
    assert table[2] == "| p | density | 0.01–0.02 | 2 | 4 | 75% | 4.50 |"


def test_worlds_of_equal_value_stay_in_one_group():
    # Values 1, 1, 1, 1, 2, 3: both terciles below 2 (1 and 1.33), so no middle group.
    runs = [run(w, w < 2, 1.0) for w in range(6)]
    features = [{"waypoints": value} for value in (1.0, 1.0, 1.0, 1.0, 2.0, 3.0)]
    rows = success_by_feature("p", runs, features, runs_per_world=1)
    assert [(r.group, r.worlds, r.success_rate) for r in rows] == [("1", 4, 0.5), ("2–3", 2, 0.0)]


def test_runs_that_do_not_fill_the_worlds_are_refused():
    with pytest.raises(ValueError, match="5 runs do not fill 3 worlds × 2 runs"):
        success_by_feature("p", [run(i, True, 1.0) for i in range(5)],
                           [{"waypoints": 2.0}] * 3, runs_per_world=2)


def test_generalize_by_feature_writes_the_split(tmp_path, capsys):
    from mjquad.cli import main

    assert main(["generalize", "--policy", "polynomial", "--forests", "2", "--by-feature",
                 "--out", str(tmp_path)]) == 0
    with (tmp_path / "generalization.csv").open() as handle:
        overall = next(csv.DictReader(handle))
    with (tmp_path / "generalization_by_feature.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    # Two forests: each numeric feature of distinct values splits them one and one.
    assert {row["feature"] for row in rows} == {
        "trunk density [1/m²]", "waypoints", "sharpest turn [deg]", "height span [m]",
        "guiding path length [m]", "start heading [deg]", "trunks", "minimum gap [m]"}
    density = [row for row in rows if row["feature"] == "trunk density [1/m²]"]
    assert [row["worlds"] for row in density] == ["1", "1"]
    # Each feature's groups hold every run once: their success rates average to the whole's.
    for feature in {row["feature"] for row in rows}:
        groups = [row for row in rows if row["feature"] == feature]
        assert sum(int(row["runs"]) for row in groups) == 2
        assert sum(float(row["success_rate"]) * int(row["runs"]) for row in groups) / 2 == (
            pytest.approx(float(overall["success_rate"])))
    assert "by world feature" in capsys.readouterr().out


def test_an_unknown_family_is_refused_with_the_families():
    from mjquad.evaluation.generalize import FAMILIES, unseen_variants
    from mjquad.evaluation.pilots import load_pilot

    with pytest.raises(ValueError, match=r"unknown procedural family 'Moon'; families: \[") as error:
        unseen_variants(load_pilot("polynomial"), 1, family="Moon")
    assert all(family in str(error.value) for family in FAMILIES)


def test_generalize_by_feature_without_unseen_worlds_is_refused(capsys):
    from mjquad.cli import main

    assert main(["generalize", "--policy", "polynomial", "--forests", "0", "--tracks", "forest_0",
                 "--by-feature"]) != 0
    assert "--by-feature splits the runs on the unseen variants: it needs --forests >= 1, got " \
        "--forests 0" in capsys.readouterr().err


def test_variants_given_to_the_evaluation_must_match_its_count():
    from mjquad.evaluation.generalize import evaluate_unseen_forests, unseen_variants
    from mjquad.evaluation.pilots import load_pilot

    pilot = load_pilot("polynomial")
    with pytest.raises(ValueError, match="2 variants given for num_forests = 3"):
        evaluate_unseen_forests(pilot, 3, variants=unseen_variants(pilot, 2))
